#!/usr/bin/env bash
# The supervisor's acceptance table, side by side in one run (lockstep, 500 Hz): each fixed law and
# the supervisor (nominal baseline, on fault S-TSMC2; a 3-cycle bumpless blend, and hard) on the
# paper scenario and on two constant faults of another joint and onset, all with the thresholds
# calibrated on the paper scenario (config/paper-sim.thresholds.toml); then the false-switch check:
# fault-free runs of three trajectories at 500 Hz and 1 kHz.
#
# usage: tests/supervisor/table.sh [OUT]   (after a build; FTC_BIN=target/release for a release one)
set -euo pipefail
cd "$(dirname "$0")/../.."
out=${1:-runs/supervisor-table}; bin=${FTC_BIN:-target/debug}
th=config/paper-sim.thresholds.toml
rm -rf "$out"; mkdir -p "$out"
hard="$out/hard.toml"
for scenario in config/paper-sim.toml tests/supervisor/joint3-onset8.toml tests/supervisor/joint1-onset12.toml; do
  name=$(basename "$scenario" .toml)
  onset=$(sed -n 's/^onset_s = \(.*\)/\1/p' "$scenario" | head -1)
  dir="$out/$name"
  "$bin/ftcctl" sim --config "$scenario" --controller all --thresholds "$th" --out "$dir" --quiet --no-mcap >/dev/null
  # The same with a hard escalation (a copy of the scenario with [supervisor] transfer = "hard").
  sed "s|^urdf = \".*\"|urdf = \"$(realpath config/fara_at2_3dof.urdf)\"|" "$scenario" > "$hard"
  printf '\n[supervisor]\ntransfer = "hard"\n' >> "$hard"
  "$bin/ftcctl" sim --config "$hard" --controller supervisor --thresholds "$th" --out "$dir/supervisor-hard" --quiet --no-mcap >/dev/null
  echo; echo "### $name (onset $onset s)"; echo
  python3 tests/supervisor/table.py "$onset" "$dir"/{baseline,s-tsmc1,s-tsmc2,supervisor,supervisor-hard}
done
echo; echo "### No false switch (fault-free, thresholds of the paper scenario)"; echo
echo "| trajectory | rate | automatic switches | closest φ̂ came to the band |"
echo "|---|---|---|---|"
for traj in paper fast large; do
  for rate in 500 1000; do
    d="$out/fault-free/$traj-$rate"
    "$bin/ftcctl" sim --config "tests/supervisor/$traj-fault-free.toml" --controller supervisor --rate "$rate" \
      --thresholds "$th" --out "$d" --quiet --no-mcap >/dev/null
    python3 tests/supervisor/closest.py "$th" "$d" "$traj" "$rate"
  done
done
