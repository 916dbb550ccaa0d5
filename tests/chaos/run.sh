#!/usr/bin/env bash
# A seeded chaos campaign against a real-time rig: kills, freezes, switches, faults, reloads,
# CPU stress, a gateway killed and its link cut, on a schedule drawn from SEED and printed first;
# then hw-bridge killed on a rig of its own and a lockstep rig under its own events; then the
# invariants as a table (tests/chaos/campaign.py, phases.py, invariants.py).
#
#   tests/chaos/run.sh [SECONDS] [SEED]        (default 1800 s, seed 1)
#
# FTC_CHAOS_BIN: the binaries (default target/release, built if missing); FTC_CHAOS_OUT: where
# the run goes (default runs/chaos-SEED-<UTC time>). Installs stress-ng (Debian) and the pinned
# Python readers (tests/python/requirements.txt, a venv under target/) when missing. The link
# events need root (a network namespace); without it they are skipped and the table says so.
# Exit 0 when every invariant holds, 1 when one does not, 2 on a usage error.
set -euo pipefail
seconds=${1:-1800}
seed=${2:-1}
[[ $seconds =~ ^[0-9]+$ && $seconds -ge 30 && $seed =~ ^[0-9]+$ ]] ||
  { echo "usage: tests/chaos/run.sh [SECONDS >= 30] [SEED]" >&2; exit 2; }
root=$(cd "$(dirname "$0")/../.." && pwd)
bin=${FTC_CHAOS_BIN:-$root/target/release}
out=${FTC_CHAOS_OUT:-$root/runs/chaos-$seed-$(date -u +%Y%m%dT%H%M%S)}
if [ ! -x "$bin/ftcctl" ]; then
  (cd "$root" && cargo build --release --workspace --bins)
fi
if ! command -v stress-ng > /dev/null; then
  if [ "$(id -u)" = 0 ]; then
    DEBIAN_FRONTEND=noninteractive apt-get install -y -q stress-ng > /dev/null
  else
    echo "stress-ng is missing (apt-get install stress-ng, as root)" >&2; exit 2
  fi
fi
venv=$root/target/py-readers
[ -x "$venv/bin/python" ] || python3 -m venv "$venv"
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check -r "$root/tests/python/requirements.txt"
mkdir -p "$out"
# The paper rig in real time with auto recovery, its URDF by absolute path.
sed -e 's/recovery = "manual"/recovery = "auto"/' \
    -e "s|urdf = \"fara_at2_3dof.urdf\"|urdf = \"$root/config/fara_at2_3dof.urdf\"|" \
    "$root/config/paper-sim.toml" > "$out/chaos.toml"
echo "chaos campaign: $seconds s, seed $seed, binaries $bin → $out" >&2
exec "$venv/bin/python" "$root/tests/chaos/campaign.py" --bin "$bin" --out "$out" \
  --config "$out/chaos.toml" --seconds "$seconds" --seed "$seed"
