# Scales envgrid-worker on the server's queue depth (GET /v1/queue) with KEDA's metrics-api scaler:
# one worker per 4 tiles waiting, down to 0 when the farm is idle (scale-down drains: SIGTERM).
# A KEDA custom resource: not validated against the core Kubernetes schemas (validate.sh skips it).
apiVersion: keda.sh/v1alpha1
kind: ScaledObject
metadata:
  name: envgrid-worker
spec:
  scaleTargetRef:
    name: envgrid-worker
  minReplicaCount: 0
  maxReplicaCount: 32
  cooldownPeriod: 300
  triggers:
    - type: metrics-api
      metadata:
        targetValue: "4"
        url: "http://envgrid-server:8420/v1/queue"
        valueLocation: "tasks_queued"
