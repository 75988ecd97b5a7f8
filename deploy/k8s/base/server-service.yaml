# The server's address for workers and users: http://ignition-server:8080.
apiVersion: v1
kind: Service
metadata:
  name: ignition-server
  labels:
    app.kubernetes.io/name: ignition
    app.kubernetes.io/component: server
spec:
  selector:
    app.kubernetes.io/name: ignition
    app.kubernetes.io/component: server
  ports:
    - name: http
      port: 8080
      targetPort: http
---
# The StatefulSet's governing service (stable pod name ignition-server-0).
apiVersion: v1
kind: Service
metadata:
  name: ignition-server-headless
  labels:
    app.kubernetes.io/name: ignition
    app.kubernetes.io/component: server
spec:
  clusterIP: None
  publishNotReadyAddresses: true
  selector:
    app.kubernetes.io/name: ignition
    app.kubernetes.io/component: server
  ports:
    - name: http
      port: 8080
      targetPort: http
