# The coordinator's stable address: workers register at cgps-coordinator:50051 and clients
# (`cgps submit`) call it there. Also the governing Service of the StatefulSet.
apiVersion: v1
kind: Service
metadata:
  name: cgps-coordinator
  labels:
    app.kubernetes.io/name: cgps
    app.kubernetes.io/component: coordinator
spec:
  selector:
    app.kubernetes.io/name: cgps
    app.kubernetes.io/component: coordinator
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
      appProtocol: grpc
    - name: metrics
      port: 9100
      targetPort: metrics
