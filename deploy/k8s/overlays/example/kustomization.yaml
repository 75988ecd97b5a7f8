# An example deployment: its own namespace, the image from a registry, 8-CPU
# workers, up to 25 of them, and a larger database volume on a named storage
# class. Copy this directory and change what differs.
#
#   kubectl create namespace ignition
#   kubectl -n ignition create secret generic ignition-worker-token \
#     --from-literal=token="$(head -c 24 /dev/urandom | base64)"
#   kubectl apply -k deploy/k8s/overlays/example
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
namespace: ignition
resources:
  - namespace.yaml
  - ../../base
images:
  - name: ignition
    newName: registry.example.com/ignition
    newTag: "0.1.0"
patches:
  - path: worker-size.yaml
  - path: server-storage.yaml
  - target:
      kind: HorizontalPodAutoscaler
      name: ignition-worker
    patch: |-
      - op: replace
        path: /spec/maxReplicas
        value: 25
