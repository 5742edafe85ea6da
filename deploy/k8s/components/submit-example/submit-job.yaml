# Submits the example run and follows it to the end. The fixed --run-id makes the submission
# idempotent: a retried pod attaches to the run it already submitted instead of starting another.
apiVersion: batch/v1
kind: Job
metadata:
  name: cgps-submit-example
  labels:
    app.kubernetes.io/name: cgps
    app.kubernetes.io/component: submit
spec:
  backoffLimit: 4
  ttlSecondsAfterFinished: 3600
  template:
    metadata:
      labels:
        app.kubernetes.io/name: cgps
        app.kubernetes.io/component: submit
    spec:
      restartPolicy: Never
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      initContainers:
        # Waits until the coordinator serves, so the Job's retries are spent on the run, not on
        # a coordinator that is still starting.
        - name: wait-for-coordinator
          image: cgps
          command: ["sh", "-c", "until cgps health cgps-coordinator:50051; do sleep 2; done"]
          resources:
            requests:
              cpu: 10m
              memory: 16Mi
            limits:
              cpu: 100m
              memory: 64Mi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
      containers:
        - name: submit
          image: cgps
          args: ["submit", "/etc/cgps/run/run.toml", "--coordinator", "http://cgps-coordinator:50051", "--run-id", "example", "--wait"]
          envFrom:
            - configMapRef:
                name: cgps-env
          env:
            - name: CGPS_AUTH_TOKEN
              valueFrom:
                secretKeyRef:
                  name: cgps-auth
                  key: token
          resources:
            requests:
              cpu: 10m
              memory: 32Mi
            limits:
              cpu: 500m
              memory: 256Mi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: run-config
              mountPath: /etc/cgps/run
              readOnly: true
      volumes:
        - name: run-config
          configMap:
            name: cgps-run-config
