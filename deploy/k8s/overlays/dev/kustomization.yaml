# A small cluster for trying cgps out (kind, minikube, k3d): its own namespace, one worker with
# modest resources, the locally built image cgps:local (pulled only if absent, so `kind load
# docker-image cgps:local` is enough), and the example submit Job.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization

namespace: cgps-dev

resources:
  - namespace.yaml
  - ../../base

components:
  - ../../components/submit-example

images:
  - name: cgps
    newName: cgps
    newTag: local

replicas:
  - name: cgps-worker
    count: 1

patches:
  - path: worker-resources.yaml
  - path: coordinator-resources.yaml
