#!/usr/bin/env bash
# The Slurm overhead of a campaign, measured in one run on this machine: the same campaign flown
# locally on one thread and on every core, then as a 4-task job array (one CPU each) on a one-node Slurm
# (scripts/slurm.sh, root), wall time from sbatch to the last task's end; both merged tables
# compared byte for byte. Writes OUT/bench_slurm.json.
#
#   sudo bash scripts/bench_slurm.sh [OUT] [CAMPAIGN]
set -euo pipefail
cd "$(dirname "$0")/.."
out=$(mkdir -p "${1:-results}" && cd "${1:-results}" && pwd)
campaign=${2:-}
pida="$PWD/target/release/pida"
[ -x "$pida" ] || cargo build --release -p pida
work=$(mktemp -d /tmp/pida-bench-slurm.XXXXXX)
trap 'bash scripts/slurm.sh down "$work/cluster" >/dev/null 2>&1 || true; rm -rf "$work"' EXIT
if [ -z "$campaign" ]; then
    # About a minute on two cores: 96 runs of 10 s, a quarter with the Genetic Filter.
    campaign="$work/campaign.toml"
    cat >"$campaign" <<'EOF'
name = "bench-slurm"
duration = 10.0
scenarios = ["step", "spiral"]
controllers = ["pida", "cascade", "se3"]
estimators = ["none", "ekf", "pf", "gf"]
seeds = { first = 1, count = 4 }
[perturb]
mass = { uniform = [-0.1, 0.1] }
EOF
fi
now() { date +%s.%N; }

ta=$(now)
"$pida" campaign run "$campaign" --out "$work/one-thread" --threads 1 >/dev/null
t0=$(now)
"$pida" campaign run "$campaign" --out "$work/local" >/dev/null
t1=$(now)
"$pida" campaign merge "$work/local" --out "$work/merged-local" >/dev/null

bash scripts/slurm.sh up "$work/cluster"
export SLURM_CONF="$work/cluster/slurm.conf"
"$pida" campaign slurm "$campaign" --tasks 4 --cpus-per-task 1 --out "$work/shared" >/dev/null
t2=$(now)
job=$(sbatch --parsable "$work/shared/campaign.sbatch" | cut -d';' -f1)
sleep 0.2
while [ -n "$(squeue -h -r -j "$job" -o %i 2>/dev/null)" ]; do sleep 0.1; done
t3=$(now)
"$pida" campaign status --check "$work/shared" >/dev/null
"$pida" campaign merge "$work/shared" --out "$work/merged-slurm" >/dev/null
identical=true
for f in results.parquet results.csv summary.md; do
    cmp -s "$work/merged-local/$f" "$work/merged-slurm/$f" || identical=false
done
runs=$(python3 -c "import json,sys; print(len(json.load(open(sys.argv[1]))['runs']))" "$work/local/campaign.json")
python3 - "$out/bench_slurm.json" "$runs" "$ta" "$t0" "$t1" "$t2" "$t3" "$identical" "$(nproc)" <<'EOF'
import json, sys
path, runs, ta, t0, t1, t2, t3, identical, cpus = sys.argv[1:]
one, local, slurm = float(t0) - float(ta), float(t1) - float(t0), float(t3) - float(t2)
r = {"runs": int(runs), "cpus": int(cpus), "one_thread_s": round(one, 2), "local_s": round(local, 2),
     "local_speedup": round(one / local, 3), "slurm_array_4_tasks_s": round(slurm, 2),
     "slurm_over_local": round(slurm / local, 3), "tables_identical": identical == "true"}
json.dump(r, open(path, "w"), indent=2)
print(json.dumps(r))
EOF
