# One CPU per worker (so --max-jobs resolves to 1) and little memory.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: cgps-worker
spec:
  template:
    spec:
      containers:
        - name: worker
          resources:
            requests:
              cpu: 250m
              memory: 256Mi
            limits:
              cpu: "1"
              memory: 1Gi
