# Workers scale with the server's `ignition_queue_depth` gauge (tasks queued
# and not yet claimed), read as an External metric (through
# prometheus-adapter, see docs/kubernetes.md). The server keeps
# outstanding_factor x (connected worker threads) tasks per running job, so
# while a job has work left, the queue per worker pod stays near its thread
# count, above the target below, and the Deployment grows to maxReplicas;
# when the jobs run out the queue empties and it shrinks to minReplicas.
# maxReplicas is therefore the real setting: size it from docs/capacity.md.
apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: ignition-worker
  labels:
    app.kubernetes.io/name: ignition
    app.kubernetes.io/component: worker
spec:
  scaleTargetRef:
    apiVersion: apps/v1
    kind: Deployment
    name: ignition-worker
  minReplicas: 1
  maxReplicas: 10
  metrics:
    - type: External
      external:
        metric:
          name: ignition_queue_depth
        target:
          type: AverageValue
          averageValue: "1"
  behavior:
    scaleUp:
      stabilizationWindowSeconds: 0
      policies:
        - type: Pods
          value: 4
          periodSeconds: 30
        - type: Percent
          value: 100
          periodSeconds: 30
      selectPolicy: Max
    scaleDown:
      # A job's first task (the min-fuel solve) runs alone: do not shrink
      # during that lull.
      stabilizationWindowSeconds: 300
      policies:
        - type: Percent
          value: 50
          periodSeconds: 60
