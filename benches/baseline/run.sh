#!/usr/bin/env bash
# beltrami against the numpy/scipy baseline (picard.py), side by side, on one mesh.
#
#   benches/baseline/run.sh [NU [NV [ITERATIONS [RUNS]]]]     (default 448 448 5 3)
#
# Writes the structured NU x NV quad mesh of the table surface with the
# independent checker (../shared/check/mesh_quality.py grid table NU NV), then
#  1. checks that both compute the same iteration: after one iteration the
#     nodes of `beltrami adapt --max-iterations 1 --stop iterations` and of
#     picard.py (spsolve, and pyamg) agree to TOL (default 1e-8, in (u, v) units
#     of the unit square; a cell is 1/(NU-1) wide);
#  2. runs ITERATIONS iterations of each, RUNS times interleaved, and prints
#     the median ms per iteration by phase and the ratios.
# beltrami's ms per iteration is the sum of its report's phases over the
# iterations (setup excluded; the first iteration's factorisation or multigrid
# setup included), picard.py's the same sum of its phases (its setup,
# topology and indices, excluded). Needs a release build; installs numpy,
# scipy and pyamg (requirements.txt) into a venv under target/ on first use.
# Environment: THREADS for beltrami (default 0: one per core), TOL.
set -euo pipefail
cd "$(dirname "$0")/../.."
nu=${1:-448}
nv=${2:-$nu}
iterations=${3:-5}
runs=${4:-3}
tol=${TOL:-1e-8}
bin=target/release/beltrami
[ -x "$bin" ] || { echo "no $bin: run cargo build --release first" >&2; exit 2; }
venv=target/baseline-venv
if ! "$venv/bin/python" -c 'import numpy, scipy, pyamg' 2>/dev/null; then
  python3 -m venv "$venv"
  "$venv/bin/pip" install -q -r benches/baseline/requirements.txt
fi
py="$venv/bin/python"
scratch=$(mktemp -d)
trap 'rm -rf "$scratch"' EXIT
mesh=$scratch/mesh.json
python3 ../shared/check/mesh_quality.py grid table "$nu" "$nv" >"$mesh"

adapt() { # adapt ITERATIONS OUT REPORT
  "$bin" adapt --surface table --mesh "$mesh" --max-iterations "$1" --stop iterations \
    --threads "${THREADS:-0}" -o "$2" --report "$3" -q
}

echo "mesh: structured ${nu}x${nv} on the table surface ($((nu * nv)) nodes), beltrami defaults (lambda2 0.002, coarse metric, sliding, gauss2)"
echo "1. one iteration, beltrami vs picard.py:"
adapt 1 "$scratch/b1.json" "$scratch/b1.report.json"
for solver in spsolve pyamg; do
  "$py" benches/baseline/picard.py "$mesh" --iterations 1 --solver "$solver" --out "$scratch/p1-$solver.json" --json >/dev/null
done
"$py" - "$scratch" "$tol" <<'PY'
import json, sys
import numpy as np
scratch, tol = sys.argv[1], float(sys.argv[2])
b = np.array(json.load(open(f"{scratch}/b1.json"))["uv"])
start = np.array(json.load(open(f"{scratch}/mesh.json"))["uv"])
moved = np.abs(b - start).max()
bad = False
for solver in ("spsolve", "pyamg"):
    p = np.array(json.load(open(f"{scratch}/p1-{solver}.json"))["uv"])
    diff = np.abs(b - p).max()
    ok = diff <= tol
    bad |= not ok
    print(f"   {solver}: max |uv difference| {diff:.2e} (nodes moved up to {moved:.2e}) {'<=' if ok else '>'} {tol:g}: {'agree' if ok else 'DISAGREE'}")
sys.exit(1 if bad else 0)
PY

echo "2. $iterations iterations, $runs runs interleaved (ms per iteration):"
for r in $(seq "$runs"); do
  adapt "$iterations" "$scratch/b.json" "$scratch/b$r.report.json"
  for solver in spsolve pyamg; do
    "$py" benches/baseline/picard.py "$mesh" --iterations "$iterations" --solver "$solver" --json >"$scratch/p$r-$solver.json"
  done
done
"$py" - "$scratch" "$runs" <<'PY'
import json, statistics, sys
scratch, runs = sys.argv[1], int(sys.argv[2])
phases = ["target_metric", "assembly", "linear", "fold_guard", "quality"]
rows = {}
for r in range(1, runs + 1):
    rep = json.load(open(f"{scratch}/b{r}.report.json"))
    k = rep["iterations"]
    per = {p: 1e3 * rep["solver"]["phases"][p] / k for p in phases}
    rows.setdefault("beltrami", []).append((per, sum(per.values())))
    for solver in ("spsolve", "pyamg"):
        res = json.load(open(f"{scratch}/p{r}-{solver}.json"))
        rows.setdefault(solver, []).append((res["ms_per_iteration"], res["total_ms_per_iteration"]))
threads = rep["solver"]["threads"]
print(f"   {'':<22}" + "".join(f"{p:>14}" for p in phases) + f"{'total':>12}   (runs)")
med = {}
for name, label in (("beltrami", f"beltrami ({threads} threads)"), ("spsolve", "scipy spsolve"), ("pyamg", "scipy + pyamg")):
    per = {p: statistics.median(x[0][p] for x in rows[name]) for p in phases}
    med[name] = statistics.median(x[1] for x in rows[name])
    runs_txt = ", ".join(f"{x[1]:.0f}" for x in rows[name])
    print(f"   {label:<22}" + "".join(f"{per[p]:>14.1f}" for p in phases) + f"{med[name]:>12.1f}   ({runs_txt})")
for solver in ("spsolve", "pyamg"):
    print(f"   ratio {solver} / beltrami: {med[solver] / med['beltrami']:.1f}x")
PY
