#!/usr/bin/env bash
# End to end, wall time with start-up and output: `ftcctl up` (lockstep, three processes) against
# `ftcctl sim` (one process) on the paper config for DURATION_S of rig time, RUNS times each in
# turn; prints the medians and the ratio sim/up (the share of in-process speed `up` reaches).
# Usage: tests/bench/up_vs_sim.sh [DURATION_S] [RUNS]   (after cargo build --release)
set -euo pipefail
root=$(cd "$(dirname "$0")/../.." && pwd)
bin=$root/target/release
duration=${1:-60}
runs=${2:-5}
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
wall() { local t0 t1; t0=$(date +%s.%N); "$@" > /dev/null 2>&1; t1=$(date +%s.%N); echo "$t1 - $t0" | bc -l; }
ups=(); sims=()
for i in $(seq "$runs"); do
  ups+=("$(wall "$bin/ftcctl" up --config "$root/config/paper-sim.toml" --duration "$duration" --rig "bench-e2e-$i" --out "$out/up-$i" --quiet)")
  sims+=("$(wall "$bin/ftcctl" sim --config "$root/config/paper-sim.toml" --duration "$duration" --out "$out/sim-$i" --quiet)")
done
median() { printf '%s\n' "$@" | sort -g | awk '{a[NR]=$1} END {print a[int((NR+1)/2)]}'; }
up=$(median "${ups[@]}"); sim=$(median "${sims[@]}")
printf 'rig time %s s, median of %s: ftcctl up %.2f s, ftcctl sim %.2f s wall; sim/up = %.2f\n' \
  "$duration" "$runs" "$up" "$sim" "$(echo "$sim / $up" | bc -l)"
