# One coordinator: it owns the runs, so there is exactly one replica, and its checkpoints live on
# a PersistentVolumeClaim so that a rescheduled pod resumes every unfinished run.
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: cgps-coordinator
  labels:
    app.kubernetes.io/name: cgps
    app.kubernetes.io/component: coordinator
spec:
  serviceName: cgps-coordinator
  replicas: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: cgps
      app.kubernetes.io/component: coordinator
  template:
    metadata:
      labels:
        app.kubernetes.io/name: cgps
        app.kubernetes.io/component: coordinator
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "9100"
        prometheus.io/path: /metrics
    spec:
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      terminationGracePeriodSeconds: 30
      containers:
        - name: coordinator
          image: cgps
          args: ["coordinator", "--listen", "0.0.0.0:50051", "--metrics-listen", "0.0.0.0:9100", "--data-dir", "/var/lib/cgps", "--auth-token-file", "/etc/cgps/auth/token"]
          envFrom:
            - configMapRef:
                name: cgps-env
          env:
            - name: OTEL_SERVICE_NAME
              value: cgps-coordinator
          ports:
            - name: grpc
              containerPort: 50051
            - name: metrics
              containerPort: 9100
          readinessProbe:
            grpc:
              port: 50051
            periodSeconds: 5
            failureThreshold: 3
          livenessProbe:
            exec:
              command: ["cgps", "health", "127.0.0.1:50051"]
            initialDelaySeconds: 10
            periodSeconds: 15
            timeoutSeconds: 5
            failureThreshold: 4
          resources:
            requests:
              cpu: 500m
              memory: 512Mi
            limits:
              cpu: "2"
              memory: 2Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: data
              mountPath: /var/lib/cgps
            - name: auth
              mountPath: /etc/cgps/auth
              readOnly: true
            - name: tmp
              mountPath: /tmp
      volumes:
        - name: auth
          secret:
            secretName: cgps-auth
        - name: tmp
          emptyDir: {}
  volumeClaimTemplates:
    - metadata:
        name: data
      spec:
        accessModes: ["ReadWriteOnce"]
        resources:
          requests:
            storage: 1Gi
