#!/usr/bin/env bash
# Real-time latency with each wait, side by side in one session: the paper scenario through the
# three processes at 500 Hz and 5 kHz, with event-only waits (`poll_us = 0`) and with the default
# polling waits (`poll_us` of config/paper-sim.toml), on an idle machine and under
# `stress-ng --cpu 2`. Prints encoder → torque latency and tick → torque-applied delay
# percentiles, the miss ratio beside the machine's floor (a bare loop of the same period and
# scheduling, timed before each run for as many cycles as the run has), the controller's late
# frames by cause, and the CPU share of each process.
# Usage: tests/bench/realtime_waits.sh [DURATION_S] [OUT_DIR]   (after cargo build --release)
# stress-ng is installed from Debian's packages when missing (needs root).
set -euo pipefail
root=$(cd "$(dirname "$0")/../.." && pwd)
bin=$root/target/release
duration=${1:-20}
out=${2:-$root/runs/bench-realtime-waits-$(date -u +%Y%m%dT%H%M%S)}
mkdir -p "$out"
if ! command -v stress-ng > /dev/null; then
  echo "installing stress-ng (Debian) ..." >&2
  apt-get install -y stress-ng > "$out/apt.log" 2>&1 || { apt-get update > /dev/null 2>&1 && apt-get install -y stress-ng >> "$out/apt.log" 2>&1; }
fi
default_poll=$(sed -n 's/^poll_us = \([0-9]*\).*/\1/p' "$root/config/paper-sim.toml")
config() { # config POLL_US RATE → a copy of the paper config with that poll, and a floor as long as the run
  local f="$out/poll-$1-$2.toml"
  sed -e "s/^poll_us = [0-9]*/poll_us = $1/" \
      -e "s/^floor_cycles = [0-9]*/floor_cycles = $(( $2 * duration ))/" \
      -e "s|urdf = \"fara_at2_3dof.urdf\"|urdf = \"$root/config/fara_at2_3dof.urdf\"|" \
      "$root/config/paper-sim.toml" > "$f"
  echo "$f"
}
run() { # run LABEL RATE POLL LOAD
  local label=$1 rate=$2 poll=$3 load=$4 stress=""
  if [[ $load == stress ]]; then stress-ng --cpu 2 --timeout $((2 * duration + 30))s > /dev/null 2>&1 & stress=$!; sleep 1; fi
  "$bin/ftcctl" up --config "$(config "$poll" "$rate")" --mode realtime --rate "$rate" --duration "$duration" \
      --rig "bench-$label" --out "$out/$label" --quiet > "$out/$label.log" 2>&1 || echo "$label: up failed (see $out/$label.log)" >&2
  if [[ -n $stress ]]; then kill "$stress" 2> /dev/null || true; wait "$stress" 2> /dev/null || true; fi
}
for rate in 500 5000; do
  for poll in 0 "$default_poll"; do
    for load in idle stress; do
      label="${rate}hz-poll${poll}-$load"
      echo "running $label ..." >&2
      run "$label" "$rate" "$poll" "$load"
    done
  done
done
python3 - "$out" "$duration" <<'PY'
import json, os, sys
out, duration = sys.argv[1], sys.argv[2]
def load(run, name):
    try:
        return json.load(open(os.path.join(out, run, name)))
    except (OSError, ValueError):
        return None
print(f"\nReal-time waits, {duration} s per run, one session ({out}):\n")
print("| rate | wait | load | latency p50 / p99 / p99.9 µs | apply delay p50 / p99 µs | miss ratio | floor jitter p99 µs | floor miss ratio | safe stops | controller late: machine / starved / not waiting | CPU bridge / controller / plant |")
print("|---|---|---|---|---|---|---|---|---|---|---|")
for run in sorted(d for d in os.listdir(out) if os.path.isdir(os.path.join(out, d))):
    d, c, p = load(run, "deadline.json"), load(run, "controller.json"), load(run, "plant.json")
    rate, wait, loadk = run.split("-")
    if d is None:
        print(f"| {rate} | {wait} | {loadk} | failed | | | | | | | |"); continue
    L, A, F = d["latency_us"], d["apply_delay_us"], d["floor_wake_jitter_us"]
    l = (c or {}).get("lateness") or {}
    cpu = lambda x: f"{x['cpu']['share'] * 100:.1f} %" if x and "cpu" in x else "?"
    wait = "event only" if wait == "poll0" else wait.replace("poll", "poll ") + " µs"
    print(f"| {rate} | {wait} | {loadk} | {L['p50']:.1f} / {L['p99']:.1f} / {L['p99_9']:.1f} | {A['p50']:.1f} / {A['p99']:.1f} | "
          f"{d['miss_ratio']:.2e} | {F['p99']:.1f} | {d['floor_miss_ratio']:.2e} | {d['safe_stops']} | "
          f"{l.get('machine', '?')} / {l.get('starved', '?')} / {l.get('not_waiting', '?')} | {cpu(d)} / {cpu(c)} / {cpu(p)} |")
PY
