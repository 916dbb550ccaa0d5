#!/usr/bin/env bash
# Old and new build side by side in one run: the lockstep throughput bench (in-process `ftcctl
# sim` with and without run.mcap, three-process `ftcctl up` with each wait) and the control-step
# bench, alternating old and new, five times each; prints each figure's median of five and the
# new/old ratio. Each lockstep bench run is one repeat without the run.mcap pairs unless
# FTC_BENCH_REPEATS / FTC_BENCH_MCAP_PAIRS say otherwise (the old side must know the knobs).
# FTC_OLD_VS_NEW_SKIP_CONTROL=1 leaves the control-step bench out (a change it cannot see). With
# FTC_BENCH_MCAP_PAIRS > 0 it also prints the pairs' figures: the recording up, --no-mcap, their ratio.
#
#   tests/bench/old_vs_new.sh <old-commit> [runs]
#
# The old commit is checked out as a git worktree under target/bench-old and built there with its
# own target directory (a cold release build takes a few minutes).
set -euo pipefail
old=${1:?usage: tests/bench/old_vs_new.sh <old-commit> [runs]}
runs=${2:-5}
export FTC_BENCH_REPEATS=${FTC_BENCH_REPEATS:-1} FTC_BENCH_MCAP_PAIRS=${FTC_BENCH_MCAP_PAIRS:-0}
root=$(cd "$(dirname "$0")/../.." && pwd)
tree=$root/target/bench-old/tree
otarget=$root/target/bench-old/target
out=$root/target/bench-old/results
mkdir -p "$out"
# The registry crates build the same in both trees: start the old target from the new one's.
if [ ! -d "$otarget/release" ] && [ -d "$root/target/release" ]; then
  mkdir -p "$otarget" && cp -a "$root/target/release" "$otarget/"
fi
if [ ! -d "$tree" ]; then
  git -C "$root" worktree add --detach "$tree" "$old" >/dev/null
fi
git -C "$tree" checkout --quiet --detach "$old"

build() { # dir target
  (cd "$1" && CARGO_TARGET_DIR=$2 cargo build --release --workspace --bins --quiet &&
    CARGO_TARGET_DIR=$2 cargo bench --no-run -p controller-svc --bench control_step \
      -p ftc-tests --bench lockstep_throughput 2>&1 | grep -o '([^)]*deps/[a-z_]*-[0-9a-f]*)' |
      tr -d '()' | xargs -n1 realpath)
}
echo "building old ($old) and new…" >&2
mapfile -t obins < <(build "$tree" "$otarget")
mapfile -t nbins < <(build "$root" "$root/target")
pick() { printf "%s\n" "$@" | grep "/$name-" | head -1 || { echo "no $name bench binary built" >&2; exit 1; }; }
name=control_step; ocs=$(pick "${obins[@]}"); ncs=$(pick "${nbins[@]}")
name=lockstep_throughput; olt=$(pick "${obins[@]}"); nlt=$(pick "${nbins[@]}")

: >"$out/lockstep.txt"; : >"$out/control.txt"; rm -f "$out"/lockstep-*.log
for i in $(seq 1 "$runs"); do
  for side in old new; do
    if [ $side = old ]; then lt=$olt; cs=$ocs; t=$otarget; d=$tree; else lt=$nlt; cs=$ncs; t=$root/target; d=$root; fi
    echo "run $i/$runs: $side" >&2
    (cd "$d" && CARGO_TARGET_DIR=$t "$lt") | tee -a "$out/lockstep-$side.log" | python3 -c '
import re, sys
side = sys.argv[1]
figures = {
    "sim": r"in-process ftcctl sim, --no-mcap\s+(\S+) cycles/s",
    "sim_mcap_share": r"in-process ftcctl sim, run.mcap .*= (\S+) of --no-mcap",
    "up_event": r"ftcctl up, event-only waits\s+(\S+) cycles/s",
    "up_poll": r"ftcctl up, poll \d+ µs then event\s+(\S+) cycles/s",
}
text = sys.stdin.read()
for name, pattern in figures.items():
    m = re.search(pattern, text)
    if not m:
        sys.exit(f"the lockstep bench printed no {name}")
    print(side, name, m.group(1))
# With FTC_BENCH_MCAP_PAIRS > 0: the recording lockstep up beside --no-mcap, pair by pair.
pairs = {
    "up_pairs_mcap": (r"run.mcap / --no-mcap\s+(\S+) / ", 1),
    "up_pairs_no_mcap": (r"run.mcap / --no-mcap\s+\S+ / (\S+) cycles/s", 1),
    "up_pairs_ratio": (r"median pair ratio (\S+),", 1),
    "ftcctl_cpu_us_mcap": (r"CPU per cycle: (\S+) µs with run.mcap", 1),
}
for name, (pattern, group) in pairs.items():
    m = re.search(pattern, text)
    if m:
        print(side, name, m.group(group))
' "$side" >>"$out/lockstep.txt"
    [ "${FTC_OLD_VS_NEW_SKIP_CONTROL:-0}" = 1 ] && continue
    (cd "$d" && "$cs" --bench --warm-up-time 2 --measurement-time 5 --noplot 2>/dev/null) |
      python3 -c '
import re, sys
side, name = sys.argv[1], None
scale = {"ns": 1, "µs": 1e3, "us": 1e3, "ms": 1e6, "s": 1e9}
for line in sys.stdin:
    m = re.match(r"(control_step_\S+)", line)
    if m:
        name = m.group(1)
    t = re.search(r"time:\s+\[\S+ \S+ (\S+) (\S+)", line)
    if t and name:
        print(side, name, float(t.group(1)) * scale[t.group(2)])
        name = None
' "$side" >>"$out/control.txt"
  done
done
python3 - "$out" <<'PY'
import sys, statistics, collections
out = sys.argv[1]
def load(f):
    d = collections.defaultdict(list)
    for line in open(f"{out}/{f}"):
        side, name, v = line.split()
        d[(name, side)].append(float(v))
    return d
import os
for f, unit, better in [("lockstep.txt", "cycles/s", "higher"), ("control.txt", "ns", "lower")]:
    if not os.path.getsize(f"{out}/{f}"):
        continue
    d = load(f)
    for name in sorted({n for n, _ in d}):
        o, n = statistics.median(d[(name, "old")]), statistics.median(d[(name, "new")])
        print(f"{name:<26} old {o:>10.1f}  new {n:>10.1f} {unit:<9} new/old {n / o:.3f}  ({better} is better; {len(d[(name,'old')])} runs each)")
PY
