# The bearer token every cgps call carries. Replace the value before deploying anywhere real
# (deploy/README.md shows a secretGenerator in an overlay that reads it from an uncommitted file).
apiVersion: v1
kind: Secret
metadata:
  name: cgps-auth
  labels:
    app.kubernetes.io/name: cgps
type: Opaque
stringData:
  token: "change-me-before-deploying"
