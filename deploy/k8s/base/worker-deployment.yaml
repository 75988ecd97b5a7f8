# Pull workers: each pod is one `ignition work` process whose solver threads
# equal its CPU request (IGNITION_WORKER__THREADS is read from
# requests.cpu, so the two cannot differ). Workers only connect out to the
# server; nothing connects to them.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: ignition-worker
  labels:
    app.kubernetes.io/name: ignition
    app.kubernetes.io/component: worker
spec:
  replicas: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: ignition
      app.kubernetes.io/component: worker
  strategy:
    type: RollingUpdate
    rollingUpdate:
      maxSurge: 25%
      maxUnavailable: 25%
  template:
    metadata:
      labels:
        app.kubernetes.io/name: ignition
        app.kubernetes.io/component: worker
    spec:
      # On SIGTERM (scale-down, rollout, node drain) the worker stops
      # claiming, lets running tasks finish for shutdown_grace_seconds (60),
      # then cancels and releases them. The pod gets 30 s more than that
      # before the kubelet's SIGKILL.
      terminationGracePeriodSeconds: 90
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: worker
          image: ignition
          args: ["work", "--token-file", "/var/run/secrets/ignition/token"]
          env:
            - name: IGNITION_WORKER__SERVER
              value: http://ignition-server:8080
            - name: IGNITION_WORKER__SHUTDOWN_GRACE_SECONDS
              value: "60"
            - name: IGNITION_WORKER__THREADS
              valueFrom:
                resourceFieldRef:
                  containerName: worker
                  resource: requests.cpu
                  divisor: "1"
            - name: IGNITION_WORKER__WORKER_ID
              valueFrom:
                fieldRef:
                  fieldPath: metadata.name
          resources:
            requests:
              cpu: "4"
              memory: 2Gi
            limits:
              cpu: "4"
              memory: 4Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: token
              mountPath: /var/run/secrets/ignition
              readOnly: true
            - name: tmp
              mountPath: /tmp
      volumes:
        - name: token
          secret:
            secretName: ignition-worker-token
            defaultMode: 0440
            items:
              - key: token
                path: token
        - name: tmp
          emptyDir: {}
