#!/bin/bash
# Result bundles against the service on loopback: a lander job of N tasks
# (default 300) run by one `ignition work` with 2 threads, then, 1 warm-up
# and 5 timed each: GET /v1/jobs/{id}/bundle, GET of its points as CSV (for
# scale), and `ignition verify` of the fetched archive. Prints each timing;
# BENCHMARKS.md reports median (min, max).
#
#   cargo build --profile test --bin ignition && N=300 bash benches/bundle.sh
set -euo pipefail
cd "$(dirname "$0")/.."
B=$PWD/target/debug/ignition
N=${N:-300}
D=$(mktemp -d)
cleanup() {
  kill "${WP:-}" "${SP:-}" 2>/dev/null || true
  wait 2>/dev/null || true
  rm -rf "$D"
}
trap cleanup EXIT
export IGNITION_SERVER__WORKER_TOKEN=bench-token
# Loopback and no client keys: the bench measures the bundle, not auth.
export IGNITION_SERVER__AUTH=none
"$B" serve --config configs/server.toml --bind 127.0.0.1:0 --database "$D/db.sqlite" > "$D/serve.log" 2>&1 &
SP=$!
for _ in $(seq 100); do
  S=$(grep -o 'listening on http://[0-9.:]*' "$D/serve.log" | head -1 | sed 's/listening on //') || true
  [ -n "${S:-}" ] && break
  sleep 0.1
done
"$B" work --server "$S" --token bench-token --threads 2 > "$D/work.log" 2>&1 &
WP=$!
JOB=$(curl -sf -X POST "$S/v1/jobs" -H 'content-type: application/json' \
  -d "{\"scenario\": {\"bundled\": \"lander-3dof\"}, \"settings\": {\"iterations\": $N, \"sampler\": \"facet\", \"seed\": 1}}" |
  python3 -c 'import json,sys; print(json.load(sys.stdin)["id"])')
while :; do
  st=$(curl -sf "$S/v1/jobs/$JOB" | python3 -c 'import json,sys; j=json.load(sys.stdin); print(j["status"], j["progress"]["accepted"])')
  case "$st" in done*) break ;; failed*|cancelled*) echo "job $st"; exit 1 ;; esac
  sleep 1
done
echo "job $JOB: $st accepted"
kill "$WP"
timed() { /usr/bin/time -f "%e" -o "$D/t" "$@" > "$D/out"; cat "$D/t"; }
for k in 0 1 2 3 4 5; do
  echo "bundle $k $(timed curl -sf -o "$D/b.tar.gz" "$S/v1/jobs/$JOB/bundle") s $(stat -c %s "$D/b.tar.gz") bytes"
done
for k in 0 1 2 3 4 5; do
  echo "points-csv $k $(timed curl -sf -o "$D/p.csv" "$S/v1/jobs/$JOB/points?format=csv&limit=10000") s"
done
for k in 0 1 2 3 4 5; do
  echo "verify $k $(timed "$B" verify "$D/b.tar.gz") s"
done
grep -c '^certificate' "$D/out" | sed 's/^/certificates checked: /'
tail -1 "$D/out"
