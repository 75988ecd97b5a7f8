#!/usr/bin/env bash
# Slurm, for real: a single-node cluster on loopback (munged, slurmctld and
# slurmd from Debian's packages, with a generated key and slurm.conf in a
# temporary directory), `ignition serve` beside it, a lander-3dof job and a
# 2-task worker array submitted with deploy/slurm/submit-job.sh and the
# project's sbatch script. One array task is scancelled mid-job. Requires:
# the job completes; no result is lost (done = accepted + rejected + dead =
# target, every task accounted for, one stored point per accepted task); the
# scancelled worker drained (SIGTERM, exit after finishing or releasing its
# tasks); the other one exits by itself once the queue is empty; and no
# process this test started is left afterwards.
#
# Needs root (to install the packages and run slurmd). Skipped, with the
# reason, only where slurm-wlm and munge cannot be installed. Uses
# $IGNITION_BIN, else the newer of target/release/ignition and
# target/debug/ignition.
# Every wait is bounded; the whole test takes about two minutes.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/../.."
repo="$PWD"
export NO_COLOR=1

ITERATIONS=120        # subproblems of the job
CANCEL_AT=20          # scancel one worker once this many are done

log() { echo "slurm-test: $*"; }
skip() { echo "slurm-test: SKIPPED: $*"; exit 0; }
fail() { echo "slurm-test: FAILED: $*" >&2; exit 1; }

# ---- the packages --------------------------------------------------------
need=()
for cmd in munged munge slurmctld slurmd sbatch squeue scancel sinfo; do
    command -v "$cmd" >/dev/null || need=(slurmctld slurmd slurm-client munge)
done
for cmd in jq curl; do
    command -v "$cmd" >/dev/null || need+=("$cmd")
done
[[ "$(id -u)" == 0 ]] || skip "not root: slurmd must run as root and the packages need installing"
if [[ ${#need[@]} -gt 0 ]]; then
    command -v apt-get >/dev/null || skip "no apt-get to install ${need[*]}"
    log "installing ${need[*]}"
    # Package scripts must not start the distribution's own daemons.
    policy=/usr/sbin/policy-rc.d made_policy=""
    if [[ ! -e "$policy" ]]; then
        printf '#!/bin/sh\nexit 101\n' >"$policy" && chmod +x "$policy" && made_policy=1
    fi
    installed=1
    export DEBIAN_FRONTEND=noninteractive
    timeout 300 apt-get update -qq >/dev/null \
        && timeout 300 apt-get install -y -qq --no-install-recommends "${need[@]}" >/dev/null \
        || installed=""
    [[ -z "$made_policy" ]] || rm -f "$policy"
    [[ -n "$installed" ]] || skip "apt-get could not install ${need[*]}"
fi

# ---- the binary ------------------------------------------------------------
target="${CARGO_TARGET_DIR:-$repo/target}"
bin="${IGNITION_BIN:-}"
if [[ -z "$bin" ]]; then
    # The newer of the two (`cargo test` builds debug/ with opt-level 3).
    for candidate in "$target/release/ignition" "$target/debug/ignition"; do
        if [[ -x "$candidate" && ( -z "$bin" || "$candidate" -nt "$bin" ) ]]; then
            bin="$candidate"
        fi
    done
fi
[[ -n "$bin" && -x "$bin" ]] || fail "no ignition binary: cargo build --release --bin ignition (or set IGNITION_BIN)"
bin="$(cd "$(dirname "$bin")" && pwd)/$(basename "$bin")"
log "binary $bin"

# ---- the temporary cluster -------------------------------------------------
tmp="$(mktemp -d "${TMPDIR:-/tmp}/ignition-slurm.XXXXXX")"
chmod 755 "$tmp"
# Every process this test starts carries this variable (so do their
# children, slurmstepd and the workers included): the final check finds
# whatever is left by it.
tag="IGNITION_SLURM_TEST=$tmp"
pids=()
array=""
started_at=$SECONDS

tagged_pids() {
    local p
    for p in /proc/[0-9]*; do
        # Unreadable entries (exited, other namespaces) are not ours.
        if { tr '\0' '\n' <"$p/environ"; } 2>/dev/null | grep -qxF -- "$tag"; then
            echo "${p#/proc/}"
        fi
    done
}

stop_pid() {  # TERM, up to $2 s, then KILL
    local pid="$1" wait_s="$2" i
    kill -TERM "$pid" 2>/dev/null || return 0
    for ((i = 0; i < wait_s * 10; i++)); do
        kill -0 "$pid" 2>/dev/null || return 0
        sleep 0.1
    done
    kill -KILL "$pid" 2>/dev/null || true
}

cleanup() {
    local rc=$? i left
    trap - EXIT INT TERM
    set +e
    if [[ $rc -ne 0 ]]; then
        for f in "$tmp"/slurmctld.log "$tmp"/slurmd.log "$tmp"/server.log "$tmp"/worker-*.out; do
            [[ -f "$f" ]] && { echo "---- $f (tail)"; tail -n 30 "$f"; }
        done
    fi
    if [[ -n "$array" ]]; then
        scancel "$array" 2>/dev/null
        for ((i = 0; i < 450; i++)); do
            [[ -z "$(squeue -h -j "$array" 2>/dev/null)" ]] && break
            sleep 0.1
        done
    fi
    # Daemons last-started first: slurmd, slurmctld, the server, munged.
    for ((i = ${#pids[@]} - 1; i >= 0; i--)); do
        stop_pid "${pids[i]}" 10
        wait "${pids[i]}" 2>/dev/null
    done
    for ((i = 0; i < 50; i++)); do
        left="$(tagged_pids)"
        [[ -z "$left" ]] && break
        sleep 0.2
    done
    if [[ -n "$left" ]]; then
        echo "slurm-test: FAILED: processes left behind:" >&2
        for p in $left; do ps -o pid=,args= -p "$p" >&2; kill -KILL "$p" 2>/dev/null; done
        rc=1
    else
        log "every process it started has stopped"
    fi
    rm -rf "$tmp"
    log "total $((SECONDS - started_at)) s"
    exit "$rc"
}
trap cleanup EXIT
trap 'exit 130' INT TERM

start() {  # start NAME CMD...: in the background, tagged, output to $tmp/NAME.out
    local name="$1"; shift
    env "$tag" "$@" >"$tmp/$name.out" 2>&1 &
    pids+=("$!")
}

wait_for() {  # wait_for SECONDS WHAT CMD...: until CMD succeeds
    local limit="$1" what="$2"; shift 2
    local until=$((SECONDS + limit))
    until "$@"; do
        ((SECONDS < until)) || fail "timed out after ${limit}s waiting for $what"
        sleep 0.5
    done
}

free_port() {
    local p
    while :; do
        p=$((20000 + RANDOM % 20000))
        (echo >"/dev/tcp/127.0.0.1/$p") 2>/dev/null || { echo "$p"; return; }
    done
}

# munged: a fresh key, its own socket.
mkdir -m 700 "$tmp/munge"
head -c 1024 /dev/urandom >"$tmp/munge/munge.key"
chmod 400 "$tmp/munge/munge.key"
sock="$tmp/munge/munge.socket"
start munged munged --foreground --force --socket="$sock" --key-file="$tmp/munge/munge.key" \
    --pid-file="$tmp/munge/munged.pid" --log-file="$tmp/munge/munged.log" \
    --seed-file="$tmp/munge/munged.seed"
wait_for 20 "munged" test -S "$sock"
munge -n -S "$sock" | unmunge -S "$sock" >/dev/null || fail "munge credentials do not round-trip"

# slurmctld and slurmd: one node with this machine's CPUs, on loopback.
host="$(hostname -s)"
cpus="$(nproc)"
mkdir -p "$tmp/state" "$tmp/spool"
cat >"$tmp/slurm.conf" <<CONF
ClusterName=ignitionci
SlurmctldHost=$host(127.0.0.1)
SlurmctldPort=$(free_port)
SlurmdPort=$(free_port)
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$sock
StateSaveLocation=$tmp/state
SlurmdSpoolDir=$tmp/spool
SlurmctldPidFile=$tmp/slurmctld.pid
SlurmdPidFile=$tmp/slurmd.pid
SlurmctldLogFile=$tmp/slurmctld.log
SlurmdLogFile=$tmp/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
SchedulerType=sched/backfill
MpiDefault=none
ReturnToService=2
AccountingStorageType=accounting_storage/none
JobAcctGatherType=jobacct_gather/none
JobCompType=jobcomp/none
KillWait=30
NodeName=ci-node NodeHostname=$host NodeAddr=127.0.0.1 CPUs=$cpus State=UNKNOWN
PartitionName=ci Nodes=ci-node Default=YES MaxTime=INFINITE State=UP
CONF
export SLURM_CONF="$tmp/slurm.conf"
start slurmctld slurmctld -D -f "$SLURM_CONF"
start slurmd slurmd -D -f "$SLURM_CONF" -N ci-node
node_idle() { [[ "$(sinfo -h -n ci-node -o %T 2>/dev/null)" == idle ]]; }
wait_for 60 "the node to be idle" node_idle
log "cluster up: 1 node, $cpus CPUs ($((SECONDS - started_at)) s)"

# ---- the server ----------------------------------------------------------
token="$(head -c 24 /dev/urandom | od -An -tx1 | tr -d ' \n')"
printf '%s\n' "$token" >"$tmp/token"
chmod 600 "$tmp/token"
start server env IGNITION_SERVER__WORKER_TOKEN="$token" IGNITION_SERVER__LEASE_SECONDS=20 IGNITION_SERVER__AUTH=none \
    "$bin" serve --bind 127.0.0.1:0 --database "$tmp/ignition.sqlite"
listening() { grep -q 'listening on http://' "$tmp/server.out"; }
wait_for 30 "the server" listening
url="$(grep -o 'listening on http://[0-9.:]*' "$tmp/server.out" | head -n1 | sed 's/^listening on //')"
curl -sf --max-time 5 "$url/readyz" >/dev/null || fail "server not ready at $url"
log "server at $url"

# ---- the job and the worker array ------------------------------------------
export IGNITION_WORKER__SERVER="$url"
export IGNITION_WORKER__TOKEN_FILE="$tmp/token"
export IGNITION_BIN="$bin"
export IGNITION_WORKER__SHUTDOWN_GRACE_SECONDS=20   # below KillWait=30
export IGNITION_WORKER__IDLE_EXIT_SECONDS=10
export IGNITION_WORKER__CLAIM_WAIT_MS=2000
unset IGNITION_WORKER__TOKEN
submitted="$(env "$tag" deploy/slurm/submit-job.sh --scenario lander-3dof \
    --iterations "$ITERATIONS" --seed 1 --workers 2 -- \
    --cpus-per-task=1 --time=10 --chdir="$tmp" --output="$tmp/worker-%A_%a.out")"
echo "$submitted"
job="$(sed -n 's/^job \([^:]*\):.*/\1/p' <<<"$submitted")"
array="$(sed -n 's/^workers: Slurm job \([0-9]*\),.*/\1/p' <<<"$submitted")"
[[ -n "$job" && -n "$array" ]] || fail "submit-job.sh printed no job or array id"

job_json() { curl -sf --max-time 5 "$url/v1/jobs/$job"; }
progress() { job_json | jq -r ".progress.$1"; }
both_running() { [[ "$(squeue -h -j "$array" -t R | wc -l)" -eq 2 ]]; }
wait_for 60 "both array tasks to run" both_running
log "array $array: 2 tasks running"
enough_done() { (( $(progress done) >= CANCEL_AT )); }
wait_for 120 "$CANCEL_AT subproblems" enough_done
before="$(job_json)"
[[ "$(jq -r .status <<<"$before")" == running ]] || fail "the job is not running at the scancel: $before"
log "scancel ${array}_1 at $(jq -r .progress.done <<<"$before") done, $(jq -r .progress.in_flight <<<"$before") in flight"
scancel "${array}_1"
gone() { [[ -z "$(squeue -h -j "${array}_1" 2>/dev/null)" ]]; }
wait_for 60 "the scancelled task to end" gone
out1="$(ls "$tmp"/worker-"${array}"_1.out)"
grep -q 'shutting down' "$out1" || fail "the scancelled worker saw no SIGTERM: $(cat "$out1")"
grep -q 'worker stopped' "$out1" || fail "the scancelled worker did not drain: $(cat "$out1")"
grep -E 'shutting down|lease released|grace period|worker stopped' "$out1" | sed 's/^/    /'
log "the scancelled worker drained and stopped"

finished() { local s; s="$(job_json | jq -r .status)"; [[ "$s" != running && "$s" != queued ]]; }
wait_for 240 "the job to finish" finished
final="$(job_json)"
echo "$final" | jq -c '{status, progress}'
check() {  # check JQ-EXPRESSION DESCRIPTION
    jq -e "$1" >/dev/null <<<"$final" || fail "$2: $(jq -c '{status, progress}' <<<"$final")"
}
check '.status == "done"' "the job did not complete"
check ".progress.target == $ITERATIONS and .progress.done == .progress.target" "not every subproblem is done"
check '.progress.accepted + .progress.rejected_total + .progress.dead == .progress.done' \
    "done != accepted + rejected + dead"
check '([.progress.rejected[]] | add) == .progress.rejected_total' "rejection causes do not add up"
check '.progress.created == .progress.done and .progress.queued == 0 and .progress.in_flight == 0' \
    "tasks left unfinished"
points="$(curl -sf --max-time 10 "$url/v1/jobs/$job/points?limit=10000" | jq .total)"
[[ "$points" == "$(jq .progress.accepted <<<"$final")" ]] \
    || fail "$points stored points for $(jq .progress.accepted <<<"$final") accepted tasks"
log "job done: $(jq -c '.progress | {done, accepted, rejected_total, dead}' <<<"$final"), $points points"

# The other worker gives its allocation back by itself (idle exit).
all_gone() { [[ -z "$(squeue -h -j "$array" 2>/dev/null)" ]]; }
wait_for 60 "the remaining worker to exit when idle" all_gone
out0="$tmp/worker-${array}_0.out"
grep -q 'worker stopped' "$out0" || fail "the remaining worker did not stop cleanly: $(cat "$out0")"
array=""
log "PASSED in $((SECONDS - started_at)) s"
