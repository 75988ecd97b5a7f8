#!/usr/bin/env bash
# Validates deploy/k8s against the Kubernetes API schemas
# (kubernetes-validate from PyPI, which bundles them, so this works offline
# once installed): every manifest of the base and of the overlays, and, where
# `kubectl` is installed, what `kubectl kustomize` renders from each
# kustomization. Then check_manifests.py checks what schemas cannot.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/../.."

KUBERNETES_VERSIONS=(1.29.0 1.33.0)
VALIDATOR="kubernetes-validate==1.37.0"

tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
python3 -m venv "$tmp/venv"
"$tmp/venv/bin/pip" install --quiet --disable-pip-version-check "$VALIDATOR"
validate() {
    local v
    for v in "${KUBERNETES_VERSIONS[@]}"; do
        "$tmp/venv/bin/kubernetes-validate" --strict --quiet -k "$v" "$@"
    done
}

# Every file a kustomization lists exists, every manifest beside it is
# listed; the files it lists as resources (complete manifests, unlike its
# patches) are validated on their own.
kustomizations=(deploy/k8s/base/kustomization.yaml deploy/k8s/overlays/*/kustomization.yaml)
mapfile -t manifests < <("$tmp/venv/bin/python" - "${kustomizations[@]}" <<'PY'
import os, sys, yaml
for path in sys.argv[1:]:
    d = os.path.dirname(path)
    k = yaml.safe_load(open(path))
    resources = k.get("resources", [])
    patches = [p["path"] for p in k.get("patches", []) if "path" in p]
    for r in resources + patches:
        if not os.path.exists(os.path.join(d, r)):
            sys.exit(f"{path}: {r} does not exist")
    for f in sorted(os.listdir(d)):
        if f.endswith(".yaml") and f != "kustomization.yaml" and f not in resources + patches:
            sys.exit(f"{path}: {f} is in the directory but not listed")
    for r in resources:
        if os.path.isfile(os.path.join(d, r)):
            print(os.path.join(d, r))
PY
)
[[ ${#manifests[@]} -gt 0 ]] || { echo "k8s: no manifests found" >&2; exit 1; }
validate "${manifests[@]}"
echo "k8s: ${#manifests[@]} manifest files valid against Kubernetes ${KUBERNETES_VERSIONS[*]}"
"$tmp/venv/bin/python" tests/k8s/check_manifests.py deploy/k8s/base/*.yaml

if command -v kubectl >/dev/null; then
    for k in "${kustomizations[@]}"; do
        dir="$(dirname "$k")"
        out="$tmp/$(echo "$dir" | tr / _).yaml"
        kubectl kustomize "$dir" >"$out"
        validate "$out"
        "$tmp/venv/bin/python" tests/k8s/check_manifests.py "$out"
        echo "k8s: $dir renders ($(grep -c '^kind:' "$out") resources) and validates"
    done
else
    echo "k8s: kubectl not installed: the kustomizations were not rendered (overlay patches unchecked)"
fi
