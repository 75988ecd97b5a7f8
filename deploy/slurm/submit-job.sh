#!/usr/bin/env bash
# Submits a reachability job to an Ignition server, then a Slurm array of
# workers sized to it (ignition-worker.sbatch next to this script).
#
#   export IGNITION_WORKER__SERVER=http://SERVER:8080
#   export IGNITION_WORKER__TOKEN_FILE=$HOME/.config/ignition/worker-token
#   export IGNITION_API_KEY_FILE=$HOME/.config/ignition/api-key   # a submit key (auth = "keys")
#   deploy/slurm/submit-job.sh --scenario kerbin-rtls --iterations 10000 -- --time=02:00:00
#
# Options (defaults in brackets):
#   --scenario NAME        bundled scenario [kerbin-rtls]
#   --scenario-file FILE   an inline scenario, as a JSON object, instead
#   --iterations N         subproblems of the job [1000]
#   --sampler S            facet or random [facet]
#   --seed N               sampler seed [0]
#   --tasks-per-worker K   one array task per K subproblems [1000]
#   --max-workers M        largest array [32]
#   --workers W            array size, instead of the two above
#   -- ARGS...             passed to sbatch (e.g. --cpus-per-task, --time, --partition)
# Prints the job id and the array's Slurm job id.
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
scenario=kerbin-rtls scenario_file="" iterations=1000 sampler=facet seed=0
per_worker=1000 max_workers=32 workers=""
die() { echo "submit-job: $*" >&2; exit 2; }
while [[ $# -gt 0 ]]; do
    case "$1" in
        --scenario) scenario="${2:?}"; shift 2 ;;
        --scenario-file) scenario_file="${2:?}"; shift 2 ;;
        --iterations) iterations="${2:?}"; shift 2 ;;
        --sampler) sampler="${2:?}"; shift 2 ;;
        --seed) seed="${2:?}"; shift 2 ;;
        --tasks-per-worker) per_worker="${2:?}"; shift 2 ;;
        --max-workers) max_workers="${2:?}"; shift 2 ;;
        --workers) workers="${2:?}"; shift 2 ;;
        --) shift; break ;;
        *) die "unknown option $1 (see the head of this script)" ;;
    esac
done
server="${IGNITION_WORKER__SERVER:?set IGNITION_WORKER__SERVER to the server URL}"
server="${server%/}"
for n in "$iterations" "$seed" "$per_worker" "$max_workers" ${workers:+"$workers"}; do
    [[ "$n" =~ ^[0-9]+$ ]] || die "not a number: $n"
done
if [[ -z "$workers" ]]; then
    workers=$(( (iterations + per_worker - 1) / per_worker ))
    (( workers <= max_workers )) || workers=$max_workers
fi
(( workers >= 1 )) || workers=1

if [[ -n "$scenario_file" ]]; then
    scenario_json="$(cat "$scenario_file")"
else
    [[ "$scenario" =~ ^[A-Za-z0-9_.-]+$ ]] || die "bad scenario name: $scenario"
    scenario_json="{\"bundled\": \"$scenario\"}"
fi
[[ "$sampler" =~ ^[a-z]+$ ]] || die "bad sampler: $sampler"
body="{\"scenario\": $scenario_json, \"settings\": {\"iterations\": $iterations, \"sampler\": \"$sampler\", \"seed\": $seed}}"

# The client key, if the server asks for one, as a header file: never on
# a command line.
auth=()
if [[ -n "${IGNITION_API_KEY_FILE:-}" ]]; then
    [[ -r "$IGNITION_API_KEY_FILE" ]] || die "cannot read IGNITION_API_KEY_FILE $IGNITION_API_KEY_FILE"
    auth=(-H @<(printf 'Authorization: Bearer %s\n' "$(tr -d ' \n' <"$IGNITION_API_KEY_FILE")"))
fi
answer="$(curl -sS --fail-with-body --max-time 30 -X POST "$server/v1/jobs" \
    -H 'content-type: application/json' "${auth[@]}" --data-binary @- <<<"$body")" \
    || die "the server refused the job: $answer"
job="$(sed -n 's/.*"id" *: *"\([^"]*\)".*/\1/p' <<<"$answer")"
[[ -n "$job" ]] || die "no job id in the answer: $answer"
echo "job $job: $iterations subproblems, $server/v1/jobs/$job"

array="$(sbatch --parsable --array="0-$((workers - 1))" --job-name="ignition-${job:0:8}" \
    "$@" "$here/ignition-worker.sbatch")"
echo "workers: Slurm job ${array%%;*}, $workers array tasks"
