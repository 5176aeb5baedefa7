# envgrid on Kubernetes (docs/farm.md): the job server as a StatefulSet with its state on a volume, the
# workers as a Deployment that drains on scale-down (SIGTERM: finish the task held, upload, exit 0).
# Image: deploy/container/Containerfile (binaries in /usr/local/bin); `command` replaces its entry point, so
# the one image runs both. Replace `envgrid:latest` with where you pushed it.
# Tokens: replace the two values below (any long random strings), e.g.
#   kubectl create secret generic envgrid-tokens --from-literal=admin=$(openssl rand -hex 32) \
#     --from-literal=worker=$(openssl rand -hex 32)
apiVersion: v1
kind: Secret
metadata:
  name: envgrid-tokens
type: Opaque
stringData:
  admin: replace-with-a-long-random-admin-token
  worker: replace-with-a-long-random-worker-token
---
apiVersion: v1
kind: Service
metadata:
  name: envgrid-server
  labels:
    app: envgrid-server
spec:
  selector:
    app: envgrid-server
  ports:
    - name: http
      port: 8420
      targetPort: http
---
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: envgrid-server
spec:
  serviceName: envgrid-server
  replicas: 1  # one server per state volume (SQLite)
  selector:
    matchLabels:
      app: envgrid-server
  template:
    metadata:
      labels:
        app: envgrid-server
    spec:
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        fsGroup: 10001
      terminationGracePeriodSeconds: 60
      containers:
        - name: server
          image: envgrid:latest
          command: ["envgrid-server", "serve", "--listen", "0.0.0.0:8420", "--state-dir", "/var/lib/envgrid",
                   "--admin-token", "$(ADMIN_TOKEN)", "--worker-token", "$(WORKER_TOKEN)"]
          env:
            - name: ADMIN_TOKEN
              valueFrom:
                secretKeyRef: {name: envgrid-tokens, key: admin}
            - name: WORKER_TOKEN
              valueFrom:
                secretKeyRef: {name: envgrid-tokens, key: worker}
          ports:
            - name: http
              containerPort: 8420
          readinessProbe:
            httpGet: {path: /readyz, port: http}
            periodSeconds: 5
          livenessProbe:
            httpGet: {path: /healthz, port: http}
            periodSeconds: 10
            failureThreshold: 6
          resources:
            requests: {cpu: "1", memory: 1Gi}
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities: {drop: [ALL]}
          volumeMounts:
            - name: state
              mountPath: /var/lib/envgrid
  volumeClaimTemplates:
    - metadata:
        name: state
      spec:
        accessModes: [ReadWriteOnce]
        resources:
          requests:
            storage: 50Gi
---
apiVersion: apps/v1
kind: Deployment
metadata:
  name: envgrid-worker
spec:
  replicas: 2  # or let keda.yaml scale it on the queue depth
  selector:
    matchLabels:
      app: envgrid-worker
  template:
    metadata:
      labels:
        app: envgrid-worker
    spec:
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
      # Longer than the longest tile plus the 120 s the worker retries an upload after SIGTERM.
      terminationGracePeriodSeconds: 1800
      containers:
        - name: worker
          image: envgrid:latest
          command: ["envgrid-worker", "work", "--server", "http://envgrid-server:8420",
                   "--token-file", "/etc/envgrid/worker", "--cache-dir", "/var/cache/envgrid",
                   "--name", "$(POD_NAME)"]
          env:
            - name: POD_NAME
              valueFrom:
                fieldRef: {fieldPath: metadata.name}
          resources:
            requests: {cpu: "4", memory: 8Gi}
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities: {drop: [ALL]}
          volumeMounts:
            - name: token
              mountPath: /etc/envgrid
              readOnly: true
            - name: cache
              mountPath: /var/cache/envgrid
      volumes:
        - name: token
          secret:
            secretName: envgrid-tokens
            items:
              - {key: worker, path: worker}
        - name: cache
          emptyDir:
            sizeLimit: 20Gi
