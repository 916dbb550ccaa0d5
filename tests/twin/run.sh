#!/usr/bin/env bash
# Usage: tests/twin/run.sh [OUT]   (after cargo build --release; about 4 minutes; then
#        python3 tests/twin/summary.py OUT for the tables)
# Acceptance runs for the real-time twin: 3 real-time runs each of s-tsmc2 and baseline with --twin,
# each also compared against the zero-delay lockstep; and lockstep delay costs for the three laws.
set -u
cd "$(dirname "$0")/../.."
B=target/release/ftcctl
O=${1:-runs/twin-study}; mkdir -p "$O"
for law in s-tsmc2 baseline; do
  $B sim --config config/paper-sim.toml --controller $law --quiet --out $O/zero-$law > /dev/null
  for i in 1 2 3; do
    d=$O/rt-$law-$i; rm -rf $d
    $B up --config config/paper-sim.toml --mode realtime --controller $law --twin --quiet --out $d > $d.log 2>&1
    echo "rc=$? $law $i" >> $O/status
    $B compare $O/zero-$law $d --json > $d.zero.json 2>> $d.log
    # compare wrote compare.* for the zero-delay pair: keep the twin's as the main one
    mv $d/compare.md $d/compare-zero-delay.md; mv $d/compare.json $d/compare-zero-delay.json
    $B compare $d/twin $d --json > /dev/null
  done
done
for law in baseline s-tsmc1 s-tsmc2; do
  for D in 0 100 200 500; do
    $B sim --config config/paper-sim.toml --controller $law --apply-delay-us $D --quiet --out $O/delay-$law-$D > /dev/null
  done
  for D in 100 200 500; do $B compare $O/delay-$law-0 $O/delay-$law-$D --json > $O/delay-$law-$D.cmp.json; done
done
echo done >> $O/status
