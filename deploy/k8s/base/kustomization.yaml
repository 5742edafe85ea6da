# The cgps service on Kubernetes: one coordinator (StatefulSet with a checkpoint volume) and a
# Deployment of workers that register with the coordinator's Service. Overlays set the
# namespace, image, replicas and resources; see deploy/README.md.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization

labels:
  - pairs:
      app.kubernetes.io/part-of: cgps
    includeSelectors: false

resources:
  - secret.yaml
  - coordinator-service.yaml
  - coordinator.yaml
  - worker.yaml

# Settings every cgps container reads from its environment. A change rolls the pods, because
# the generated name carries a hash of the content.
configMapGenerator:
  - name: cgps-env
    literals:
      - CGPS_LOG_FORMAT=json
      - RUST_LOG=info
# To export traces, add OTEL_EXPORTER_OTLP_ENDPOINT (an OTLP/gRPC collector) to cgps-env in an
# overlay; deploy/README.md shows the patch.

images:
  - name: cgps
    newTag: "0.1.0"
