# An example run: a Job that submits run.toml with `cgps submit --wait` and succeeds when the
# run finishes. A component, so an overlay opts in (overlays/dev does) and a production overlay
# does not get a stray Job.
apiVersion: kustomize.config.k8s.io/v1alpha1
kind: Component

resources:
  - submit-job.yaml

configMapGenerator:
  - name: cgps-run-config
    files:
      - run.toml
