#!/usr/bin/env bash
# Soak: the paper rig in real time for SOAK_S seconds (default 1800) at 500 Hz, with a switch of
# law every 10 s (alternating bumpless and hard) and an actuator fault injected on joint 3 at every
# full minute and cleared 30 s later. Prints the services' memory (VmRSS) at start and end and the
# rig's deadline figures. Usage: tests/soak/run.sh [BIN_DIR] [OUT_DIR]
set -euo pipefail
root=$(cd "$(dirname "$0")/../.." && pwd)
bin=${1:-$root/target/release}
out=${2:-$root/runs/soak-$(date -u +%Y%m%dT%H%M%S)}
soak_s=${SOAK_S:-1800}
rig=soak
mkdir -p "$out"
sed -e 's/recovery = "manual"/recovery = "auto"/' \
    -e "s|urdf = \"fara_at2_3dof.urdf\"|urdf = \"$root/config/fara_at2_3dof.urdf\"|" \
    "$root/config/paper-sim.toml" > "$out/soak.toml"
"$bin/ftcctl" up --config "$out/soak.toml" --mode realtime --duration "$soak_s" --rig $rig \
    --out "$out/run" --quiet > "$out/up.log" 2>&1 &
up=$!
rss() { # VmRSS in kB of the three services of this rig
  for p in plant-sim controller-svc hw-bridge; do
    pid=$(pgrep -f "$bin/$p --config $out/run/config.toml" | head -1 || true)
    echo -n "$p=$(awk '/VmRSS/ {print $2}' /proc/"$pid"/status 2>/dev/null || echo '?')kB "
  done
  echo
}
until "$bin/ftcctl" status --rig $rig --json > /dev/null 2>&1; do sleep 0.5; done
sleep 5
echo "start: $(rss)" | tee "$out/memory.txt"
laws=(s-tsmc1 baseline s-tsmc2)
t0=$(date +%s); n=0; ok=0; refused=0; faults=0
while kill -0 $up 2> /dev/null; do
  now=$(( $(date +%s) - t0 ))
  (( now >= soak_s - 15 )) && break
  hard=""; (( n % 2 == 1 )) && hard="--hard"
  if "$bin/ftcctl" switch "${laws[n % 3]}" $hard --rig $rig >> "$out/switches.log" 2>&1; then
    ok=$((ok + 1)); n=$((n + 1))
  else
    refused=$((refused + 1))
  fi
  if (( now % 60 < 10 )); then
    "$bin/ftcctl" fault inject --joint 3 --f-nm -30 --rig $rig >> "$out/faults.log" 2>&1 && faults=$((faults + 1))
  elif (( now % 60 >= 30 && now % 60 < 40 )); then
    "$bin/ftcctl" fault clear --joint 3 --rig $rig >> "$out/faults.log" 2>&1 || true
  fi
  if (( now % 300 < 10 )); then echo "t=${now}s: $(rss)" >> "$out/memory.txt"; fi
  sleep 10
done
echo "end: $(rss)" | tee -a "$out/memory.txt"
"$bin/ftcctl" report --rig $rig > "$out/final_report.txt" 2>&1 || true
wait $up || true
echo "switches applied $ok, refused $refused (retried), fault injections $faults"
grep -A4 "^| cycles" "$out/run/report.md" || tail -20 "$out/up.log"
