# Ignition on Kubernetes: one server (StatefulSet, SQLite on a volume) and a
# Deployment of pull workers scaled by the server's queue depth. The worker
# token comes from the Secret `ignition-worker-token` (key `token`), which is
# not part of this kustomization: create it first (docs/kubernetes.md).
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
labels:
  - pairs:
      app.kubernetes.io/part-of: ignition
    includeSelectors: false
resources:
  - server-service.yaml
  - server-statefulset.yaml
  - worker-deployment.yaml
  - worker-hpa.yaml
