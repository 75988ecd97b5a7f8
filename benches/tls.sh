#!/bin/bash
# The cost of HTTPS on loopback: two `ignition serve` processes, one
# over plain HTTP and one over HTTPS with a certificate a
# private CA made here (openssl), then, alternating, 1 warm-up and R timed
# runs each (default 21) of: a fresh connection's GET /v1/version (curl's
# time_total, the TLS handshake included) and the client command `ignition
# jobs` (a new process, connection and handshake each); then, on one kept
# connection, 200 GETs of /v1/version in one curl (the steady cost per
# request of a long-lived worker or dashboard). Prints median, min and max
# of each.
#
#   cargo build --profile test --bin ignition && bash benches/tls.sh
set -euo pipefail
cd "$(dirname "$0")/.."
B=$PWD/target/debug/ignition
R=${R:-21}
D=$(mktemp -d)
cleanup() {
  kill "${HP:-}" "${SP:-}" 2>/dev/null || true
  wait 2>/dev/null || true
  rm -rf "$D"
}
trap cleanup EXIT
openssl req -x509 -newkey ec -pkeyopt ec_paramgen_curve:P-256 -nodes -days 2 \
  -subj "/CN=bench CA" -keyout "$D/ca.key" -out "$D/ca.pem" 2>/dev/null
openssl req -newkey ec -pkeyopt ec_paramgen_curve:P-256 -nodes -subj "/CN=127.0.0.1" \
  -keyout "$D/server.key" -out "$D/server.csr" 2>/dev/null
openssl x509 -req -in "$D/server.csr" -CA "$D/ca.pem" -CAkey "$D/ca.key" -CAcreateserial -days 2 \
  -extfile <(printf "subjectAltName=IP:127.0.0.1") -out "$D/server.crt" 2>/dev/null
export IGNITION_SERVER__WORKER_TOKEN=bench-token IGNITION_SERVER__AUTH=none
export IGNITION_CLIENT_CONFIG=/nonexistent
started() {
  for _ in $(seq 100); do
    u=$(grep -o 'listening on https\?://[0-9.:]*' "$1" | head -1 | sed 's/listening on //') || true
    [ -n "${u:-}" ] && { echo "$u"; return; }
    sleep 0.1
  done
  echo "server did not start: $1" >&2; cat "$1" >&2; exit 1
}
"$B" serve --bind 127.0.0.1:0 --database "$D/db.sqlite" > "$D/http.log" 2>&1 &
HP=$!
"$B" serve --bind 127.0.0.1:0 --database "$D/tls.sqlite" \
  --tls-cert "$D/server.crt" --tls-key "$D/server.key" > "$D/https.log" 2>&1 &
SP=$!
H=$(started "$D/http.log")
S=$(started "$D/https.log")
curl_ms() { curl -sf -o /dev/null -w '%{time_total}\n' "$@" | awk '{printf "%.2f\n", 1000 * $1}'; }
cli_ms() {
  local t0 t1
  t0=$(date +%s%N); "$B" jobs "$@" > /dev/null; t1=$(date +%s%N)
  awk -v d=$((t1 - t0)) 'BEGIN {printf "%.2f\n", d / 1e6}'
}
for k in $(seq 0 "$R"); do
  a=$(curl_ms "$H/v1/version"); b=$(curl_ms --cacert "$D/ca.pem" "$S/v1/version")
  c=$(cli_ms --server "$H"); d=$(cli_ms --server "$S" --ca-file "$D/ca.pem")
  [ "$k" = 0 ] && continue   # warm-up
  echo "$a" >> "$D/curl_http"; echo "$b" >> "$D/curl_https"
  echo "$c" >> "$D/cli_http"; echo "$d" >> "$D/cli_https"
done
kept_ms() {
  local urls=() t0 t1
  for _ in $(seq 200); do urls+=(-o /dev/null "$1/v1/version"); done
  shift
  t0=$(date +%s%N); curl -sf "$@" "${urls[@]}"; t1=$(date +%s%N)
  awk -v d=$((t1 - t0)) 'BEGIN {printf "%.3f\n", d / 1e6 / 200}'
}
for k in $(seq 0 5); do
  a=$(kept_ms "$H"); b=$(kept_ms "$S" --cacert "$D/ca.pem")
  [ "$k" = 0 ] && continue
  echo "$a" >> "$D/kept_http"; echo "$b" >> "$D/kept_https"
done
for f in curl_http curl_https cli_http cli_https kept_http kept_https; do
  sort -n "$D/$f" | awk -v name="$f" '{v[NR] = $1} END {printf "%-10s median %.3f ms, min %.3f, max %.3f (%d runs)\n", name, v[int((NR + 1) / 2)], v[1], v[NR], NR}'
done
