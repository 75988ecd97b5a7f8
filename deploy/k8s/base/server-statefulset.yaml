# The job server: exactly one replica. All state is one SQLite file (WAL) on
# the PersistentVolumeClaim `data`; a second replica would be a second,
# unrelated server. Recreate (not rolling) semantics come from the
# StatefulSet: the old pod is gone before the new one mounts the volume.
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: ignition-server
  labels:
    app.kubernetes.io/name: ignition
    app.kubernetes.io/component: server
spec:
  replicas: 1
  serviceName: ignition-server-headless
  podManagementPolicy: OrderedReady
  selector:
    matchLabels:
      app.kubernetes.io/name: ignition
      app.kubernetes.io/component: server
  template:
    metadata:
      labels:
        app.kubernetes.io/name: ignition
        app.kubernetes.io/component: server
      annotations:
        # For a Prometheus that discovers pods by annotation; with the
        # Prometheus Operator, point a PodMonitor at port `http`, path /metrics.
        prometheus.io/scrape: "true"
        prometheus.io/port: "8080"
        prometheus.io/path: /metrics
    spec:
      # SIGTERM: the server stops accepting and closes the database.
      terminationGracePeriodSeconds: 30
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        fsGroupChangePolicy: OnRootMismatch
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: server
          image: ignition
          args: ["serve", "--config", "/etc/ignition/server.toml"]
          env:
            - name: IGNITION_SERVER__BIND
              value: "0.0.0.0:8080"
            - name: IGNITION_SERVER__DATABASE
              value: /var/lib/ignition/data/ignition.sqlite
            - name: IGNITION_SERVER__WORKER_TOKEN
              valueFrom:
                secretKeyRef:
                  name: ignition-worker-token
                  key: token
          ports:
            - name: http
              containerPort: 8080
          livenessProbe:
            httpGet:
              path: /healthz
              port: http
            periodSeconds: 10
            timeoutSeconds: 5
            failureThreshold: 6
          readinessProbe:
            httpGet:
              path: /readyz
              port: http
            periodSeconds: 5
            timeoutSeconds: 5
            failureThreshold: 3
          # Opening a large database rebuilds every job's hull from its points.
          startupProbe:
            httpGet:
              path: /healthz
              port: http
            periodSeconds: 5
            failureThreshold: 60
          resources:
            requests:
              cpu: "1"
              memory: 1Gi
            limits:
              memory: 4Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: data
              mountPath: /var/lib/ignition/data
            - name: tmp
              mountPath: /tmp
      volumes:
        - name: tmp
          emptyDir: {}
  volumeClaimTemplates:
    - metadata:
        name: data
      spec:
        accessModes: ["ReadWriteOnce"]
        resources:
          requests:
            storage: 10Gi
