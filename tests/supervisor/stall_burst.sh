#!/usr/bin/env bash
# What the supervisor would have done in a burst of machine stalls: a real-time run of the paper
# scenario under S-TSMC2 (the law the 30-minute soak tripped with) is recorded while plant-sim is
# frozen for FREEZE_MS every PERIOD_MS over BURST_S seconds from 8 s on (SIGSTOP/SIGCONT: the bridge
# latches stale states and flags stalls, as in the soak's burst); then the recording is replayed
# into the supervisor in process (`ftcctl replay --controller supervisor`), which books the same
# frames the rig's controller saw. Prints both reports' switches and the stall counts.
#
# usage: tests/supervisor/stall_burst.sh [OUT] [FREEZE_MS] [PERIOD_MS] [BURST_S]   (as root, after a build)
set -euo pipefail
cd "$(dirname "$0")/../.."
out=${1:-runs/stall-burst}; freeze_ms=${2:-8}; period_ms=${3:-20}; burst_s=${4:-1}
bin=${FTC_BIN:-target/debug}
rm -rf "$out"; mkdir -p "$out"
"$bin/ftcctl" calibrate --config config/paper-sim.toml --out "$out/cal" >/dev/null
"$bin/ftcctl" up --config config/paper-sim.toml --mode realtime --controller s-tsmc2 --duration 16 \
  --rig stall-burst --out "$out/rt" --quiet > "$out/up.log" 2>&1 &
up=$!
sleep 8.5   # the services' start-up, then 8 s of the run (the fault came at 5 s)
plant=$(pgrep -f "plant-sim --config $out/rt/config.toml" | head -1)
end=$(( $(date +%s%N) + burst_s * 1000000000 ))
while [ "$(date +%s%N)" -lt "$end" ]; do
  kill -STOP "$plant"; sleep "$(printf '0.%03d' "$freeze_ms")"; kill -CONT "$plant"
  sleep "$(printf '0.%03d' $(( period_ms - freeze_ms )))"
done
wait "$up" || true
"$bin/ftcctl" replay "$out/rt/run.mcap" --controller supervisor --thresholds "$out/cal/thresholds.toml" \
  --out "$out/replay" --no-mcap >/dev/null
python3 - "$out" <<'PY'
import csv, json, sys
out = sys.argv[1]
rt = json.load(open(f"{out}/rt/report.json"))
st = rt["deadline"]["stalls"]
print(f"recorded (s-tsmc2): {rt['deadline']['safe_stops']} safe stops, {st['count']} stalls, "
      f"{st['cycles_affected']} cycles flagged stall, {rt['deadline']['late']} late, {rt['deadline']['missed']} missed")
rows = list(csv.DictReader(open(f"{out}/replay/trace.csv")))
print("replayed into the supervisor: its switches")
prev = None
for r in rows:
    if r["controller"] != prev:
        print(f"  cycle {r['cycle']:>6} t {float(r['t']):7.3f} s → {r['controller']:8} ({r['supervisor']})")
        prev = r["controller"]
PY
