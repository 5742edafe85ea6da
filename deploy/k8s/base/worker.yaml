# Workers: stateless, so a Deployment; scale with `kubectl scale deployment/cgps-worker
# --replicas=N`. Each registers with the coordinator's Service and advertises its pod IP
# (pod hostnames are not resolvable without a headless Service per pod).
apiVersion: apps/v1
kind: Deployment
metadata:
  name: cgps-worker
  labels:
    app.kubernetes.io/name: cgps
    app.kubernetes.io/component: worker
spec:
  replicas: 3
  selector:
    matchLabels:
      app.kubernetes.io/name: cgps
      app.kubernetes.io/component: worker
  template:
    metadata:
      labels:
        app.kubernetes.io/name: cgps
        app.kubernetes.io/component: worker
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "9101"
        prometheus.io/path: /metrics
    spec:
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      # SIGTERM drains a worker: it takes no new jobs and waits up to --drain-timeout (60 s by
      # default) for its running ones, so the kubelet must wait longer than that.
      terminationGracePeriodSeconds: 75
      containers:
        - name: worker
          image: cgps
          args: ["worker", "--coordinator", "http://cgps-coordinator:50051", "--listen", "0.0.0.0:50052", "--advertise", "http://$(POD_IP):50052", "--metrics-listen", "0.0.0.0:9101", "--max-jobs", "$(CPU_LIMIT)", "--auth-token-file", "/etc/cgps/auth/token"]
          envFrom:
            - configMapRef:
                name: cgps-env
          env:
            - name: OTEL_SERVICE_NAME
              value: cgps-worker
            - name: POD_IP
              valueFrom:
                fieldRef:
                  fieldPath: status.podIP
            # One job per CPU of the limit (rounded up), so jobs never fight over a throttled CPU.
            - name: CPU_LIMIT
              valueFrom:
                resourceFieldRef:
                  containerName: worker
                  resource: limits.cpu
                  divisor: "1"
          ports:
            - name: grpc
              containerPort: 50052
            - name: metrics
              containerPort: 9101
          readinessProbe:
            grpc:
              port: 50052
            periodSeconds: 5
            failureThreshold: 3
          livenessProbe:
            exec:
              command: ["cgps", "health", "127.0.0.1:50052"]
            initialDelaySeconds: 10
            periodSeconds: 15
            timeoutSeconds: 5
            failureThreshold: 4
          resources:
            requests:
              cpu: "1"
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
