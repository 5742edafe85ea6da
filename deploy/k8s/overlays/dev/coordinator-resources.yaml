# A small coordinator for a laptop cluster.
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: cgps-coordinator
spec:
  template:
    spec:
      containers:
        - name: coordinator
          resources:
            requests:
              cpu: 250m
              memory: 256Mi
            limits:
              cpu: "1"
              memory: 1Gi
