# 8 solver threads per worker pod: the thread count follows requests.cpu.
# A longer shutdown grace for long tasks, and the pod's grace 30 s above it.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: ignition-worker
spec:
  template:
    spec:
      terminationGracePeriodSeconds: 150
      containers:
        - name: worker
          env:
            - name: IGNITION_WORKER__SHUTDOWN_GRACE_SECONDS
              value: "120"
          resources:
            requests:
              cpu: "8"
              memory: 4Gi
            limits:
              cpu: "8"
              memory: 8Gi
