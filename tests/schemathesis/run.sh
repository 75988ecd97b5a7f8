#!/usr/bin/env bash
# Schema-driven fuzzing of a live server: schemathesis reads the served
# OpenAPI document, generates requests for every operation (valid and
# invalid ones), and checks that no answer is a server error and that every
# answer matches the schema declared for its status. The server is the
# `ignition` binary on a loopback port with a temp database; it is stopped
# on exit.
#
# One worker: with two threads, hypothesis parsing sources in both at once
# failed on CI's Python 3.11.2 with "AST constructor recursion depth
# mismatch" (that Python's AST constructor shares one recursion counter
# between threads). A tool error, not a server one.
#
# Bounded: MAX_EXAMPLES generated cases per operation (default 30); the
# caller bounds the time (`timeout`).
set -euo pipefail
cd "$(dirname "$0")/../.."

SCHEMATHESIS_VERSION=4.32.5
MAX_EXAMPLES=${MAX_EXAMPLES:-30}
VENV=${SCHEMATHESIS_VENV:-target/schemathesis-venv}
TOKEN=schemathesis-token

echo "== schemathesis $SCHEMATHESIS_VERSION"
if ! "$VENV/bin/schemathesis" --version 2>/dev/null | grep -q "$SCHEMATHESIS_VERSION"; then
    python3 -m venv "$VENV"
    "$VENV/bin/pip" install --quiet --disable-pip-version-check "schemathesis==$SCHEMATHESIS_VERSION"
fi

echo "== build the server"
# The binary `cargo test --workspace` built (the integration tests run it):
# the same command is a no-op after it. `cargo build --bin ignition` would
# resolve the library's features for the one package, and rebuild it.
cargo test --workspace --no-run --quiet
BIN=target/debug/ignition

work=$(mktemp -d)
server_pid=
cleanup() {
    if [ -n "$server_pid" ]; then
        kill "$server_pid" 2>/dev/null || true
        wait "$server_pid" 2>/dev/null || true
    fi
    rm -rf "$work"
}
trap cleanup EXIT

port=$(python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
cat > "$work/server.toml" <<TOML
bind = "127.0.0.1:$port"
database = "$work/service.sqlite"
worker_token = "$TOKEN"
# Loopback, no client keys: the one header below (the worker token) then
# reaches every route, so every operation is fuzzed past its auth check.
auth = "none"
# Claims answer at once instead of long-polling; jobs stay small.
max_claim_wait_ms = 50
max_iterations = 50
TOML

"$BIN" serve --config "$work/server.toml" > "$work/server.out" 2> "$work/server.err" &
server_pid=$!
url="http://127.0.0.1:$port"
for _ in $(seq 1 100); do
    if grep -q "listening on" "$work/server.out" 2>/dev/null; then
        break
    fi
    if ! kill -0 "$server_pid" 2>/dev/null; then
        cat "$work/server.err"
        echo "the server did not start" >&2
        exit 1
    fi
    sleep 0.2
done
grep -q "listening on" "$work/server.out"
echo "server on $url"

echo "== fuzz every operation"
status=0
# The event stream of a job that runs stays open until the job ends (no
# worker runs here), past any request timeout: its route is tested by the
# service tests (events::*) instead.
"$VENV/bin/schemathesis" run "$url/v1/openapi.json" \
    --exclude-path '/v1/jobs/{id}/events' \
    --checks not_a_server_error,response_schema_conformance \
    --header "Authorization: Bearer $TOKEN" \
    --max-examples "$MAX_EXAMPLES" \
    --seed 1 \
    --workers 1 \
    --request-timeout 10 \
    --generation-database none \
    --no-color \
    --report junit --report-dir "$work/report" \
    || status=$?
if grep -q "panicked" "$work/server.err"; then
    echo "the server logged a panic:" >&2
    grep -B2 -A10 "panicked" "$work/server.err" >&2
    status=1
fi
exit $status
