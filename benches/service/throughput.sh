#!/usr/bin/env bash
# Service throughput: many small jobs at once, and status polling under load.
#
#   benches/service/throughput.sh [JOBS] [ITERATIONS]
#
# Needs a release build (cargo build --release), python3 and wrk (Debian's
# `wrk` package). Runs, on a scratch data folder each, `beltrami serve` on
# 127.0.0.1 (a free port) and:
#  1. single-job rate: 20 jobs with 1 worker and 1 solver thread, one after
#     the other (jobs per second of one core);
#  2. JOBS (default 200) jobs submitted at once with the default workers (one
#     per core, one solver thread each), jobs per second until all succeed,
#     while wrk polls GET /v1/jobs/{id} round-robin over their ids (POLL_CONNS
#     connections, default 20, each pausing POLL_DELAY_MS, default 50 ms,
#     between requests: about 400 requests a second) and reports p50/p99.
# Each job: structured:101x101 on the table surface (10 201 nodes), ITERATIONS
# (default 20) Picard iterations (`stop: iterations`).
# Environment: WORKERS (default: cores) and SOLVER_THREADS for step 2.
set -euo pipefail
cd "$(dirname "$0")/../.."
jobs=${1:-200}
iterations=${2:-20}
bin=target/release/beltrami
[ -x "$bin" ] || { echo "no $bin: run cargo build --release first" >&2; exit 2; }
command -v wrk >/dev/null || { echo "wrk is missing (apt-get install wrk)" >&2; exit 2; }
here=benches/service
cores=$(nproc)
scratch=$(mktemp -d)
server=""
cleanup() {
  if [ -n "$server" ]; then kill "$server" 2>/dev/null || true; wait "$server" 2>/dev/null || true; fi
  rm -rf "$scratch"
}
trap cleanup EXIT

cat >"$scratch/spec.json" <<JSON
{"mesh": {"generate": "structured:101x101"},
 "surface": {"kind": "builtin", "name": "table"},
 "params": {"max_iterations": $iterations, "stop": "iterations"}}
JSON

# start NAME ARGS...: starts the service on a data folder of its own, sets $addr
start() {
  local name=$1; shift
  mkdir -p "$scratch/$name"
  "$bin" serve --addr 127.0.0.1:0 --data "$scratch/$name" --log-format json \
    --queue-capacity 10000 --max-queued-per-tenant 10000 "$@" 2>"$scratch/$name/log" &
  server=$!
  addr=""
  for _ in $(seq 100); do
    addr=$(python3 -c '
import json, sys
for line in open(sys.argv[1]):
    try: e = json.loads(line)
    except ValueError: continue
    if e.get("message") == "beltrami is serving": print(e["addr"]); break
' "$scratch/$name/log")
    [ -n "$addr" ] && break
    sleep 0.1
  done
  [ -n "$addr" ] || { echo "the service did not start:" >&2; cat "$scratch/$name/log" >&2; exit 1; }
  grep '"beltrami is serving"' "$scratch/$name/log" | python3 -c '
import json, sys
e = json.loads(sys.stdin.readline())
print("  service at %s: %s workers, %s threads per solve" % (e["addr"], e["workers"], e["threads_per_solve"]))'
}

stop() {
  kill "$server"; wait "$server" 2>/dev/null || true; server=""
}

echo "single-job rate (1 worker, 1 solver thread, 20 jobs of structured:101x101, $iterations iterations):"
start single --workers 1 --solver-threads 1
single=$(python3 "$here/jobs.py" "$addr" 20 "$scratch/spec.json" "$scratch/single.ids")
echo "  $single"
stop

echo "batch ($jobs jobs at once, default workers${WORKERS:+ = $WORKERS}), polled by wrk:"
args=()
[ -n "${WORKERS:-}" ] && args+=(--workers "$WORKERS")
[ -n "${SOLVER_THREADS:-}" ] && args+=(--solver-threads "$SOLVER_THREADS")
start batch "${args[@]}"
# poll for about 80 % of the batch's expected time, so that every request
# falls while all cores solve
rate=$(python3 -c 'import json,sys; print(json.loads(sys.argv[1])["jobs_per_second"])' "$single")
poll_s=$(python3 -c "print(max(3, int(0.8 * $jobs / ($cores * $rate))))")
python3 "$here/jobs.py" "$addr" "$jobs" "$scratch/spec.json" "$scratch/batch.ids" >"$scratch/batch.json" &
submitter=$!
for _ in $(seq 200); do [ -s "$scratch/batch.ids" ] && break; sleep 0.05; done
wrk -t 1 -c "${POLL_CONNS:-20}" -d "${poll_s}s" --timeout 5s -s "$here/poll.lua" "http://$addr" \
  -- "$scratch/batch.ids" "${POLL_DELAY_MS:-50}" | tail -n 1 >"$scratch/poll.json"
wait "$submitter"
batch=$(cat "$scratch/batch.json")
poll=$(cat "$scratch/poll.json")
echo "  $batch"
echo "  polling ${poll_s} s: $poll"
# the same polling on the idle service (every job done), for comparison
idle=$(wrk -t 1 -c "${POLL_CONNS:-20}" -d 10s --timeout 5s -s "$here/poll.lua" "http://$addr" \
  -- "$scratch/batch.ids" "${POLL_DELAY_MS:-50}" | tail -n 1)
echo "  polling 10 s, idle: $idle"
stop

python3 - "$single" "$batch" "$poll" "$cores" "$idle" <<'PY'
import json, sys
single, batch, poll = (json.loads(a) for a in sys.argv[1:4])
cores = int(sys.argv[4])
idle = json.loads(sys.argv[5])
ideal = cores * single["jobs_per_second"]
ratio = batch["jobs_per_second"] / ideal
print(f"jobs/s {batch['jobs_per_second']:.2f}; cores x single-job rate {cores} x {single['jobs_per_second']:.2f} = {ideal:.2f}; "
      f"ratio {ratio:.2f} (target >= 0.80)")
print(f"GET /v1/jobs/{{id}} while solving: {poll['requests']} requests, p50 {poll['p50_ms']:.2f} ms, "
      f"p99 {poll['p99_ms']:.2f} ms, max {poll['max_ms']:.2f} ms (target p99 <= 10 ms), "
      f"{poll['non_2xx']} non-2xx, {poll['errors']} errors; idle: p50 {idle['p50_ms']:.2f} ms, p99 {idle['p99_ms']:.2f} ms")
print(f"seconds a job: {single['seconds_per_job']:.3f} alone, {batch['seconds_per_job']:.3f} in the batch; "
      f"busy workers in the batch {batch['busy_workers']:.2f} of {cores}")
PY
