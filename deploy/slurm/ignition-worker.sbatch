#!/usr/bin/env bash
# An array of Ignition pull workers: each array task is one `ignition work`
# process with one solver thread per CPU Slurm gives it. Workers need no
# inbound network, only the server's URL. Submit with submit-job.sh, or:
#
#   export IGNITION_WORKER__SERVER=http://SERVER:8080
#   export IGNITION_WORKER__TOKEN_FILE=$HOME/.config/ignition/worker-token
#   sbatch --array=0-15 deploy/slurm/ignition-worker.sbatch
#
# Stopping: Slurm sends SIGTERM 120 s (up to 180 s) before the time limit
# (--signal below) and on scancel; the worker stops claiming, finishes its
# running tasks within IGNITION_WORKER__SHUTDOWN_GRACE_SECONDS, releases the
# ones it cannot finish, and exits 0. Keep the grace below the signal's lead
# time, and below the cluster's KillWait (`scontrol show config | grep KillWait`)
# if you scancel workers whose tasks are long. A task lost anyway (SIGKILL,
# node failure) returns to the queue when its lease expires.
#
#SBATCH --job-name=ignition-worker
#SBATCH --cpus-per-task=8
#SBATCH --ntasks=1
#SBATCH --time=04:00:00
#SBATCH --signal=B:TERM@120
#SBATCH --output=ignition-worker-%A_%a.out
set -euo pipefail

# Everything is a setting of the worker (configs/worker.toml keys as
# IGNITION_WORKER__<KEY>), exported by the submitting shell; the defaults here
# suit batch jobs.
: "${IGNITION_WORKER__SERVER:?set IGNITION_WORKER__SERVER to the server URL, e.g. http://10.0.0.5:8080}"
if [[ -z "${IGNITION_WORKER__TOKEN:-}" ]]; then
    export IGNITION_WORKER__TOKEN_FILE="${IGNITION_WORKER__TOKEN_FILE:-$HOME/.config/ignition/worker-token}"
    if [[ ! -r "$IGNITION_WORKER__TOKEN_FILE" ]]; then
        echo "ignition-worker: token file $IGNITION_WORKER__TOKEN_FILE is not readable" >&2
        exit 2
    fi
fi
# Shorter than the 120 s lead of --signal, so that released leases reach the
# server before Slurm's SIGKILL at the time limit.
export IGNITION_WORKER__SHUTDOWN_GRACE_SECONDS="${IGNITION_WORKER__SHUTDOWN_GRACE_SECONDS:-60}"
# Give the allocation back once the server has had no task for 5 minutes.
export IGNITION_WORKER__IDLE_EXIT_SECONDS="${IGNITION_WORKER__IDLE_EXIT_SECONDS:-300}"
export IGNITION_WORKER__WORKER_ID="${IGNITION_WORKER__WORKER_ID:-slurm-${SLURM_ARRAY_JOB_ID:-$SLURM_JOB_ID}_${SLURM_ARRAY_TASK_ID:-0}-$(hostname -s)}"

IGNITION_BIN="${IGNITION_BIN:-ignition}"
args=(work --threads "${SLURM_CPUS_PER_TASK:-1}")
if [[ -n "${IGNITION_WORKER_CONFIG:-}" ]]; then
    args+=(--config "$IGNITION_WORKER_CONFIG")
fi
echo "ignition-worker: job ${SLURM_JOB_ID:-?} on $(hostname -s), ${SLURM_CPUS_PER_TASK:-1} threads, server $IGNITION_WORKER__SERVER"
# exec: the worker is the batch shell itself, so `--signal=B:TERM` and
# scancel's SIGTERM reach it directly.
exec "$IGNITION_BIN" "${args[@]}"
