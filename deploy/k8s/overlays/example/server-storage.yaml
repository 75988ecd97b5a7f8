# 50 GiB on the cluster's SSD class; docs/capacity.md gives what the database
# grows by per 10,000 subproblems.
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: ignition-server
spec:
  volumeClaimTemplates:
    - metadata:
        name: data
      spec:
        accessModes: ["ReadWriteOnce"]
        storageClassName: fast-ssd
        resources:
          requests:
            storage: 50Gi
