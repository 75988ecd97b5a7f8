"""What the Kubernetes schemas cannot check about deploy/k8s: the worker's
threads follow its CPU request, the pod's termination grace covers the
worker's shutdown grace, the server is one replica with its database on a
claim, probes on /healthz and /readyz, and the token from a Secret.

Usage: python3 check_manifests.py FILE...  (rendered or plain manifests)
"""

import sys

import yaml

MARGIN_S = 10  # the worker needs this long after its grace to release leases


def env_of(container):
    return {e["name"]: e for e in container.get("env", [])}


def check_worker(doc, where):
    spec = doc["spec"]["template"]["spec"]
    (worker,) = [c for c in spec["containers"] if c["name"] == "worker"]
    env = env_of(worker)
    threads = env.get("IGNITION_WORKER__THREADS")
    if threads is None or threads.get("valueFrom", {}).get("resourceFieldRef", {}).get(
        "resource"
    ) != "requests.cpu":
        raise SystemExit(f"{where}: IGNITION_WORKER__THREADS must come from requests.cpu")
    if "--threads" in worker.get("args", []):
        raise SystemExit(f"{where}: --threads would override the CPU request")
    if "cpu" not in worker.get("resources", {}).get("requests", {}):
        raise SystemExit(f"{where}: the worker has no CPU request")
    grace = int(env.get("IGNITION_WORKER__SHUTDOWN_GRACE_SECONDS", {}).get("value", "60"))
    pod_grace = spec.get("terminationGracePeriodSeconds", 30)
    if pod_grace < grace + MARGIN_S:
        raise SystemExit(
            f"{where}: terminationGracePeriodSeconds {pod_grace} < shutdown grace {grace} + {MARGIN_S}"
        )
    if "--token-file" not in worker.get("args", []):
        raise SystemExit(f"{where}: the worker must read its token from a file")
    return f"worker: threads = requests.cpu ({worker['resources']['requests']['cpu']}), grace {grace} s, pod grace {pod_grace} s"


def check_server(doc, where):
    spec = doc["spec"]
    if spec.get("replicas") != 1:
        raise SystemExit(f"{where}: the server must be exactly one replica (one SQLite file)")
    claims = [t["metadata"]["name"] for t in spec.get("volumeClaimTemplates", [])]
    (server,) = spec["template"]["spec"]["containers"]
    mounts = {m["name"]: m["mountPath"] for m in server.get("volumeMounts", [])}
    database = env_of(server)["IGNITION_SERVER__DATABASE"]["value"]
    if not any(database.startswith(mounts.get(c, "//") + "/") for c in claims):
        raise SystemExit(f"{where}: the database {database} is not on a volume claim")
    if server["livenessProbe"]["httpGet"]["path"] != "/healthz":
        raise SystemExit(f"{where}: liveness must probe /healthz")
    if server["readinessProbe"]["httpGet"]["path"] != "/readyz":
        raise SystemExit(f"{where}: readiness must probe /readyz")
    token = env_of(server)["IGNITION_SERVER__WORKER_TOKEN"]
    if "secretKeyRef" not in token.get("valueFrom", {}):
        raise SystemExit(f"{where}: the worker token must come from a Secret")
    return f"server: 1 replica, database {database} on claim {claims}"


def main(paths):
    seen = set()
    for path in paths:
        with open(path) as f:
            for doc in yaml.safe_load_all(f):
                if not doc or "metadata" not in doc:
                    continue
                kind = doc.get("kind")
                where = f"{path}: {kind}/{doc['metadata']['name']}"
                if kind == "Deployment" and doc["metadata"]["name"] == "ignition-worker":
                    print(f"ok {where}: {check_worker(doc, where)}")
                    seen.add(kind)
                elif kind == "StatefulSet" and doc["metadata"]["name"] == "ignition-server":
                    print(f"ok {where}: {check_server(doc, where)}")
                    seen.add(kind)
                elif kind == "HorizontalPodAutoscaler":
                    names = [m["external"]["metric"]["name"] for m in doc["spec"]["metrics"]]
                    if names != ["ignition_queue_depth"]:
                        raise SystemExit(f"{where}: must scale on ignition_queue_depth, not {names}")
                    print(f"ok {where}: scales on {names[0]}, max {doc['spec']['maxReplicas']}")
                    seen.add(kind)
    missing = {"Deployment", "StatefulSet", "HorizontalPodAutoscaler"} - seen
    if missing:
        raise SystemExit(f"no {', '.join(sorted(missing))} in {' '.join(paths)}")


if __name__ == "__main__":
    main(sys.argv[1:])
