#!/usr/bin/env bash
# The figures of the two-host gateway (docs/two-hosts.md), side by side in one run: the rig's
# real-time figures at 500 Hz, 1 kHz and 2 kHz with its controller local and on the other host,
# the machine's floor, a remote request's round trip and the telemetry a remote client gets.
# Needs root (two network namespaces joined by a veth pair, as tests/src/hosts.rs makes them) and
# a release build (cargo build --release --workspace). Prints Markdown tables: the rig's, the
# network's floor, what the link adds against it, the tracking remote against local and against
# the remote run's lockstep twin, each rate's remote cycle hop by hop (report.json → link), the
# machine under each run (each vCPU's steal time, the stalls the bridge saw beside the run's late
# cycles, the kernel's preemption model, DAMON), the remote requests'.
#   usage: tests/bench/two_hosts.sh [SECONDS per run, default 10] [netem args, e.g. "delay 1ms loss 1%"]
#   environment: RATES (default "500 1000 2000"), FTC_BIN (default target/release), GW_PRIO (the
#   gateways' SCHED_FIFO priority, default 75), GW_ARGS (more gateway flags: --batched, --cpus 1, --torque-thread,
#   --cycle-fifo-priority 80 --cycle-cpus 1), WAKE=kernel (the rig without the config's
#   cpu_wake_latency_us, the floor too), IDLE_POLL=1 (the rig's processes and the floor's hold
#   poll idle CPUs: [realtime] idle_poll), UDP_ARGS (more flags for the default remote run's
#   rig-side gateway: --cycle-poll-us 0, --cycle-one-thread), UDP_GW_PRIO and UDP_GW_ARGS (both
#   gateways' priority and more flags in that run only), UDP_B_ARGS (more flags for its other
#   gateway), ZENOH=0 (no third run per rate with the cycle on zenoh's transport,
#   --cycle-on-zenoh: for trying UDP levers), KEEP_W=DIR (the runs' folders and logs there, not
#   in a fresh /tmp folder), TRACE=1 (the kernel's trace of each default remote run, and what
#   held each late cycle: tests/bench/late_cycles.py)
# The first table's "remote (zenoh)" rows are the remote controller behind the two zenoh gateways
# on their defaults, which carry the cycle on a UDP socket of their own, each datagram sealed with
# a key told over zenoh (docs/two-hosts.md); the same with the cycle on zenoh's transport is the
# second table's.
set -euo pipefail
cd "$(dirname "$0")/../.."
ROOT=$PWD; BIN=${FTC_BIN:-$ROOT/target/release}; SECS=${1:-10}; NETEM=${2:-}
PY=$ROOT/target/py-readers/bin/python
# The Python readers' venv, as the tests make it (tests/src/lib.rs: python()), if none is there yet.
if [ ! -x $PY ]; then python3 -m venv $ROOT/target/py-readers; fi
$PY -m pip install --quiet --disable-pip-version-check -r $ROOT/tests/python/requirements.txt
W=${KEEP_W:-$(mktemp -d /tmp/ftc-bench-XXXX)}; mkdir -p $W; PIN=/run/ftc-bench-ns; N=$$
A=fb${N}a; B=fb${N}b; AADDR=10.250.0.1; EP=tcp/$AADDR:7447
T=/sys/kernel/tracing; TRACE_WAS=""
cleanup() {
  if [ -n "${hold:-}" ]; then kill $hold 2>/dev/null || true; fi
  if [ -n "$TRACE_WAS" ]; then trace_restore; fi
  for h in $A $B; do for p in $(ip netns pids $h 2>/dev/null); do kill -9 $p 2>/dev/null || true; done
    umount $PIN/$h.mnt 2>/dev/null || true; rm -f $PIN/$h.mnt; ip netns del $h 2>/dev/null || true; done
}
trap cleanup EXIT
# TRACE=1: ftrace's scheduler, interrupt and timer events on CLOCK_MONOTONIC (the runs' own
# clock), recorded around each remote run and put back as they were at the end.
TRACE_EVENTS="sched:sched_switch sched:sched_wakeup irq:softirq_entry irq:softirq_exit irq:irq_handler_entry
  irq_vectors:local_timer_entry irq_vectors:reschedule_entry irq_vectors:call_function_single_entry
  timer:hrtimer_start timer:hrtimer_expire_entry workqueue:workqueue_execute_start"
trace_restore() {
  echo 0 > $T/tracing_on; echo > $T/set_event; echo > $T/trace
  read -r clock kb <<< "$TRACE_WAS"; echo $clock > $T/trace_clock; echo $kb > $T/buffer_size_kb
}
if [ "${TRACE:-0}" = 1 ]; then
  mountpoint -q $T || mount -t tracefs nodev $T
  TRACE_WAS="$(sed 's/.*\[\(.*\)\].*/\1/' $T/trace_clock) $(grep -o '^[0-9]*' $T/buffer_size_kb)"
  echo 0 > $T/tracing_on; echo mono > $T/trace_clock; echo 200000 > $T/buffer_size_kb
  echo > $T/set_event; for e in $TRACE_EVENTS; do echo $e >> $T/set_event; done
fi
trace() { # trace TAG on | trace TAG off FILE (the default remote runs only: late_cycles.py knows their threads)
  if [ -z "$TRACE_WAS" ] || [ "$1" != remote ]; then return 0; fi
  shift
  if [ $1 = on ]; then echo > $T/trace; echo 1 > $T/tracing_on; else echo 0 > $T/tracing_on; cat $T/trace > $2; echo > $T/trace; fi
}
# Each vCPU's steal time (ms, /proc/stat: the hypervisor ran something else) over a run.
steal() { awk -v hz=$(getconf CLK_TCK) '/^cpu[0-9]/ {printf "%s=%d ", $1, $9 * 1000 / hz}' /proc/stat; }
mkdir -p $PIN; mountpoint -q $PIN || { mount --bind $PIN $PIN; mount --make-private $PIN; }
for h in $A $B; do
  ip netns add $h; ip -n $h link set lo up; touch $PIN/$h.mnt
  unshare --mount=$PIN/$h.mnt --propagation private sh -c 'mount -t tmpfs tmpfs /dev/shm && mkdir -p /tmp/iceoryx2 && mount -t tmpfs tmpfs /tmp/iceoryx2'
done
ip link add v${N}a type veth peer name v${N}b
ip link set v${N}a netns $A; ip link set v${N}b netns $B
ip -n $A addr add $AADDR/24 dev v${N}a; ip -n $B addr add 10.250.0.2/24 dev v${N}b
ip -n $A link set v${N}a up; ip -n $B link set v${N}b up
if [ -n "$NETEM" ]; then ip netns exec $A tc qdisc add dev v${N}a root netem $NETEM; fi
on() { local h=$1; shift; nsenter --net=/run/netns/$h --mount=$PIN/$h.mnt -- "$@"; }

cfg() { # cfg RATE MODE → a config file
  sed -e 's/recovery = "manual"/recovery = "auto"/' -e "s|urdf = \"fara_at2_3dof.urdf\"|urdf = \"$ROOT/config/fara_at2_3dof.urdf\"|" \
      -e "s/duration_s = 20.0/duration_s = $SECS.0\nmode = \"$2\"/" -e "s/rate_hz = 500.0/rate_hz = $1.0/" \
      -e "${WAKE_SED:-}" -e "${IDLE_SED:-}" $ROOT/config/paper-sim.toml > $W/rig-$1-$2.toml
  echo $W/rig-$1-$2.toml
}
figures() { # figures RUN_DIR → "miss p50 p99 floor_miss floor_p99 stops"
  # A loop that never closed (every cycle still in start-up: no answer ever came in time) has no
  # cycle to count a miss over; it reads as every cycle missed and no latency, not as a clean run.
  python3 -c "
import json,sys; d=json.load(open('$1/deadline.json')); closed = d['cycles'] > 0
miss, lat = (d['miss_ratio'], d['latency_us']) if closed else (1.0, {'p50': float('nan'), 'p99': float('nan')})
print('%.2e | %.0f | %.0f | %.2e | %.0f | %d' % (miss, lat['p50'], lat['p99'], d['floor_miss_ratio'], d['floor_wake_jitter_us']['p99'], d['safe_stops']))"
}
# The bare network's floor, before the rig's runs: a UDP ping-pong of a torque frame's size
# (64 bytes) at 500 Hz between the two namespaces, blocking and polling; then zenoh's.
floor=""
# The floor runs under the machine setting the rig's runs ask for: the config's idle-CPU wake-up
# latency (/dev/cpu_dma_latency; with IDLE_POLL=1 the rig's idle pollers too), held as the rig's
# processes hold it (ftcctl hold-wake-latency), or the kernel's own with WAKE=kernel.
WAKE_SED=""; hold=""; IDLE_SED=""; idle_flag=""
if [ "${IDLE_POLL:-0}" = 1 ]; then IDLE_SED='s/^\[realtime\].*/&\nidle_poll = true/'; idle_flag=--idle-poll; fi
if [ "${WAKE:-}" = kernel ]; then WAKE_SED="/^cpu_wake_latency_us/d"
else
  us=$(sed -n 's/^cpu_wake_latency_us = \([0-9]*\).*/\1/p' $ROOT/config/paper-sim.toml)
  if [ -n "$us" ]; then
    $BIN/ftcctl hold-wake-latency $us $idle_flag & hold=$!
  fi
fi
for mode in blocking polling; do
  on $B python3 $ROOT/tests/bench/udp_floor.py echo 7500 $mode & echo_pid=$!; sleep 0.5
  floor="$floor$(on $A python3 $ROOT/tests/bench/udp_floor.py ping 10.250.0.2 7500 $mode 500 2000 64)"$'\n'
  wait $echo_pid 2>/dev/null || true
done
# zenoh's own ping-pong, with the gateway's settings (its transport as GW_ARGS chooses it).
zt=lowlatency; case " ${GW_ARGS:-} " in *" --batched "*) zt=batched;; esac
for mode in blocking polling; do
  on $B $PY $ROOT/tests/bench/zenoh_floor.py pong tcp/10.250.0.2:7449 $mode $zt & pong_pid=$!; sleep 1
  # A failed floor row must not stop the rig's table (the interface: the first table, whatever fails).
  floor="$floor$(on $A $PY $ROOT/tests/bench/zenoh_floor.py ping tcp/10.250.0.2:7449 $mode $zt 500 2000 64 || true)"$'\n'
  kill $pong_pid 2>/dev/null || true; wait $pong_pid 2>/dev/null || true
done
# The same in Rust, the gateway's zenoh crate (gateway/src/bin/zenoh-floor.rs): zenoh's floor,
# where Python's binding only bounds it from above. Its pong answers from zenoh's callback.
for mode in blocking polling; do
  on $B $BIN/zenoh-floor pong tcp/10.250.0.2:7449 $zt & pong_pid=$!; sleep 1
  floor="$floor$(on $A $BIN/zenoh-floor ping tcp/10.250.0.2:7449 $mode $zt 500 2000 64 || true)"$'\n'
  kill $pong_pid 2>/dev/null || true; wait $pong_pid 2>/dev/null || true
done
if [ -n "$hold" ]; then kill $hold; wait $hold 2>/dev/null || true; fi
echo "| rate | controller | miss ratio | latency p50 µs | p99 µs | floor miss ratio | floor jitter p99 µs | safe stops |"
echo "|---|---|---|---|---|---|---|---|"
# Ends every process of both hosts, and waits until they are gone (up to 10 s, then SIGKILL): a
# gateway still closing holds its port, and the next run's gateway could not listen on it.
settle() {
  for p in $(ip netns pids $A) $(ip netns pids $B); do kill $p 2>/dev/null || true; done
  for _ in $(seq 100); do [ -z "$(ip netns pids $A)$(ip netns pids $B)" ] && return 0; sleep 0.1; done
  for p in $(ip netns pids $A) $(ip netns pids $B); do kill -9 $p 2>/dev/null || true; done; sleep 0.5
}
# remote RATE TAG [GATEWAY A FLAGS]: a remote-controller run into $W/TAG-RATE, then compared with
# the local one (the twin's comparison moved aside to compare-twin.*).
remote() {
  local rate=$1 tag=$2; shift 2; local c=$W/rig-$rate-realtime.toml
  trace $tag on; echo "before $(steal)" > $W/steal-$tag-$rate
  on $A $BIN/ftcctl up --remote-controller --twin --config $c --rig r$rate --out $W/$tag-$rate --quiet > $W/$tag-$rate.log 2>&1 &
  local up=$!
  on $A $BIN/ftcctl gateway --rig r$rate --listen $EP --remote-controller --fifo-priority ${prio:-${GW_PRIO:-75}} ${GW_ARGS:-} ${both:-} "$@" > /dev/null 2> $W/gwa-$tag-$rate.log &
  on $B $BIN/ftcctl gateway --rig r$rate --connect $EP --fifo-priority ${prio:-${GW_PRIO:-75}} ${GW_ARGS:-} ${both:-} ${bonly:-} > /dev/null 2> $W/gwb-$tag-$rate.log &
  sleep 1
  on $B $BIN/controller-svc --config $c --rig r$rate > /dev/null 2> $W/ctl-$tag-$rate.log &
  # A run that ends in error (a twin with no clean cycle to compare) still has its figures.
  wait $up || echo "ftcctl up exited $?" >> $W/$tag-$rate.log
  echo "after $(steal)" >> $W/steal-$tag-$rate; trace $tag off $W/$tag-$rate.ftrace
  settle
  for f in md json; do mv $W/$tag-$rate/compare.$f $W/$tag-$rate/compare-twin.$f 2>/dev/null || true; done
  $BIN/ftcctl compare $W/local-$rate $W/$tag-$rate --json > /dev/null 2>> $W/compare.log || true
}
# Each rate: local, remote on the gateways' defaults (the cycle on their sealed UDP socket), then
# remote with the cycle on zenoh's transport (--cycle-on-zenoh); ZENOH=0: not that one.
placements="remote"; if [ "${ZENOH:-1}" != 0 ]; then placements="$placements zenoh"; fi
zenoh_rows=""
for rate in ${RATES:-500 1000 2000}; do
  c=$(cfg $rate realtime)
  echo "before $(steal)" > $W/steal-local-$rate
  on $A $BIN/ftcctl up --config $c --rig l$rate --out $W/local-$rate --quiet > $W/local-$rate.log 2>&1
  echo "after $(steal)" >> $W/steal-local-$rate
  echo "| $rate Hz | local | $(figures $W/local-$rate) |"
  prio=${UDP_GW_PRIO:-} both=${UDP_GW_ARGS:-} bonly=${UDP_B_ARGS:-} remote $rate remote ${UDP_ARGS:-}
  echo "| $rate Hz | remote (zenoh) | $(figures $W/remote-$rate) |"
  if [ "${ZENOH:-1}" != 0 ]; then
    remote $rate zenoh --cycle-on-zenoh
    zenoh_rows="$zenoh_rows| $rate Hz | remote, the cycle on zenoh's transport | $(figures $W/zenoh-$rate) |"$'\n'
  fi
done
echo; echo "remote (zenoh): the controller on host B behind the two zenoh gateways on their defaults, the cycle (encoder out, torque back) on their own UDP socket, each datagram sealed with a key told over zenoh."
if [ -n "$zenoh_rows" ]; then
  echo; echo "The same remote runs with the cycle on zenoh's transport too (--cycle-on-zenoh):"; echo
  echo "| rate | placement | miss ratio | latency p50 µs | p99 µs | floor miss ratio | floor jitter p99 µs | safe stops |"
  echo "|---|---|---|---|---|---|---|---|"
  printf '%s' "$zenoh_rows"
fi

echo; echo "The bare network between the hosts, and zenoh over it (64 bytes at 500 Hz, 2000 round trips):"; echo
echo "| network floor | round trip p50 µs | p90 µs | p99 µs |"; echo "|---|---|---|---|"
printf '%s' "$floor" | python3 -c "
import json, sys
for line in sys.stdin:
    if line.strip():
        d = json.loads(line); what = 'zenoh ping-pong (%s, %s transport)' % (d.get('implementation', 'python').capitalize(), d['transport']) if 'transport' in d else 'UDP ping-pong'
        print('| %s, %s | %.0f | %.0f | %.0f |' % (what, d['mode'], d['p50_us'], d['p90_us'], d['p99_us']))"

# What the link adds (remote p50 − local p50 of the same rate) against the polling UDP round
# trip, and the tracking: remote against local, and against the remote run's lockstep twins.
printf '%s' "$floor" > $W/floor.jsonl
python3 - $W "$placements" ${RATES:-500 1000 2000} <<'PY'
import json, os, sys
w, placements, rates = sys.argv[1], sys.argv[2].split(), sys.argv[3:]
label = {"remote": "the gateways' default (the cycle over sealed UDP)", "zenoh": "the cycle on zenoh"}
udp = [json.loads(l) for l in open(f"{w}/floor.jsonl") if l.strip() and "transport" not in l]
poll = next((d["p50_us"] for d in udp if d["mode"] == "polling"), float("nan"))
def load(path):
    try: return json.load(open(path))
    except (OSError, ValueError): return None
def ratio(c, phase):
    p = next((p for p in (c or {}).get("phases", []) if p["name"] == phase), None)
    r = p and p["worst_joint"]["median_abs_e_rad"]["ratio"]
    return "–" if r is None else "×%.2f" % r
print("\nWhat the link adds, against the bare network measured above (UDP polling round trip p50 %.0f µs):\n" % poll)
print("| rate, the link's cost | local p50 µs | remote p50 µs | remote − local µs | ÷ UDP polling round trip | remote p99 µs | remote ÷ local miss ratio |")
print("|---|---|---|---|---|---|---|")
for r in rates:
  for pl in placements:
    l, m = load(f"{w}/local-{r}/deadline.json"), load(f"{w}/{pl}-{r}/deadline.json")
    if not l or not m: continue
    if not m["cycles"] or not l["cycles"]:
        which, run = ("remote", m) if not m["cycles"] else ("local", l)
        print("| %s Hz, %s | the %s loop never closed: every cycle in start-up (%d) |" % (r, label[pl], which, run["startup_cycles"]))
        continue
    add = m["latency_us"]["p50"] - l["latency_us"]["p50"]
    miss = m["miss_ratio"] / l["miss_ratio"] if l["miss_ratio"] else float("inf")
    print("| %s Hz, %s | %.0f | %.0f | %.0f | %.1f | %.0f | %.1f |" % (r, label[pl], l["latency_us"]["p50"], m["latency_us"]["p50"], add, add / poll, m["latency_us"]["p99"], miss))
print("\nTracking, worst joint's median |e| (ftcctl compare, over the cycles no flag touched):\n")
print("| rate, tracking | remote ÷ local, before the fault | after | remote ÷ its lockstep twin at the measured delay (µs), before | remote ÷ zero-delay twin, before |")
print("|---|---|---|---|---|")
for r in rates:
  for pl in placements:
    d = f"{w}/{pl}-{r}"
    c, rep = load(f"{d}/compare.json"), load(f"{d}/report.json") or {}
    t = rep.get("twin", {})
    if not c: continue
    print("| %s Hz, %s | %s | %s | %s (%s) | %s |" % (r, label[pl], ratio(c, "before_fault"), ratio(c, "after_fault"),
          ratio(t.get("comparison"), "before_fault"), t.get("apply_delay_us", "–"), ratio(t.get("zero_delay", {}).get("comparison"), "before_fault")))
PY

# Where each remote cycle's time went: the run's report (report.json → link), from the hand-over
# times each frame carries across the link.
for rate in ${RATES:-500 1000 2000}; do for pl in $placements; do
  what="the gateways' default, the cycle over sealed UDP"; if [ $pl = zenoh ]; then what="the cycle on zenoh"; fi
  echo; echo "Remote cycle at $rate Hz, hop by hop ($what):"
  sed -n '/^| hop | host/,/^The hops/p' $W/$pl-$rate/report.md || true
done; done

# The machine under each run: what the hypervisor took from each vCPU (steal), the stalls the
# bridge saw (it woke a period or more late, or the plant's state at a tick was stale: deadline.json
# → stalls) beside the run's late cycles, the kernel's preemption model and DAMON's memory scanner
# (kdamond), which that model does not preempt.
preempt=$(sed -n 's/.*(\(.*\)).*/\1/p' /sys/kernel/debug/sched/preempt 2>/dev/null || true)
if [ -z "$preempt" ]; then preempt=$(dmesg 2>/dev/null | sed -n 's/.*Dynamic Preempt: \([a-z]*\).*/\1/p' | tail -1); fi
damon=$(cat /sys/kernel/mm/damon/admin/kdamonds/*/state 2>/dev/null | sort | uniq -c | awk '{printf "%s %s ", $1, $2}')
cpuidle=$(cat /sys/devices/system/cpu/cpuidle/current_driver 2>/dev/null || echo none)
echo; echo "The machine under each run (kernel preemption: ${preempt:-unknown}; DAMON's kdamonds: ${damon:-none}; cpuidle driver: $cpuidle; idle pollers: ${IDLE_POLL:-0}):"; echo
echo "| rate | placement | vCPU steal ms, each CPU | stalls the bridge saw (longest ms) | cycles in a stall's settling | late or missed cycles |"
echo "|---|---|---|---|---|---|"
for rate in ${RATES:-500 1000 2000}; do for pl in local $placements; do
  f=$W/steal-$pl-$rate; [ -f $f ] || continue
  python3 - $f $rate $pl $W/$pl-$rate/deadline.json <<'PY'
import json, sys
rows = dict(l.split(" ", 1) for l in open(sys.argv[1]).read().splitlines() if " " in l)
parse = lambda r: {k: int(v) for k, v in (x.split("=") for x in r.split())}
b, a = parse(rows.get("before", "")), parse(rows.get("after", ""))
try: d = json.load(open(sys.argv[4]))
except (OSError, ValueError): d = {}
s = d.get("stalls", {})
stalls = "%d (%.1f)" % (s["count"], s["longest_ms"]) if s else "–"
print("| %s Hz | %s | %s | %s | %s | %s |" % (sys.argv[2], sys.argv[3], " / ".join("%d" % (a[c] - b[c]) for c in sorted(b) if c in a),
      stalls, s.get("cycles_affected", "–"), d["late"] + d["missed"] if d else "–"))
PY
done; done
if [ -n "$TRACE_WAS" ]; then
  for rate in ${RATES:-500 1000 2000}; do
    [ -f $W/remote-$rate.ftrace ] || continue
    echo; echo "What held each late cycle of the remote run at $rate Hz (the gateways' default), from the kernel's trace (late_cycles.py):"; echo
    $PY $ROOT/tests/bench/late_cycles.py $W/remote-$rate $W/remote-$rate.ftrace $((1000000 / rate)) || true
  done
fi

# A request's round trip and the telemetry a remote client reads, on a lockstep rig (as fast as it goes).
c=$(cfg 500 lockstep); sed -i "s/duration_s = $SECS.0/duration_s = 3600.0/" $c
for role in plant-sim controller-svc hw-bridge; do on $A $BIN/$role --config $c --rig ls > /dev/null 2>> $W/ls.log & sleep 0.5; done
on $A $BIN/ftcctl gateway --rig ls --listen $EP > /dev/null 2> $W/gwa-ls.log &
on $B $BIN/ftcctl gateway --rig ls --connect $EP > /dev/null 2> $W/gwb-ls.log &
sleep 3
cat > $W/rtt.py <<'PY'
import json, statistics, struct, sys, time, zenoh
ep, rig, secs = sys.argv[1], sys.argv[2], float(sys.argv[3])
conf = zenoh.Config(); conf.insert_json5("connect/endpoints", json.dumps([ep])); conf.insert_json5("listen/endpoints", "[]"); conf.insert_json5("scouting/multicast/enabled", "false")
s = zenoh.open(conf); n = [0]
sub = s.declare_subscriber(f"ftc/{rig}/json/telemetry", lambda x: n.__setitem__(0, n[0] + 1))
t0 = time.monotonic(); time.sleep(secs); got = n[0]; dt = time.monotonic() - t0; sub.undeclare()
rtt = []
for _ in range(200):
    t = time.perf_counter()
    for r in s.get(f"ftc/{rig}/channel/bridge", payload=struct.pack("<II", 1, 0), timeout=2.0): pass
    rtt.append((time.perf_counter() - t) * 1e6)
print(json.dumps({"telemetry_per_s": got / dt, "rtt_p50_us": statistics.median(rtt), "rtt_p99_us": sorted(rtt)[197]}))
PY
k0=$(on $A $BIN/ftcctl status --rig ls --json | python3 -c 'import json,sys; print(json.load(sys.stdin)["cycle"])'); t0=$(date +%s.%N)
r=$(on $B $PY $W/rtt.py $EP ls $SECS)
k1=$(on $A $BIN/ftcctl status --rig ls --json | python3 -c 'import json,sys; print(json.load(sys.stdin)["cycle"])'); t1=$(date +%s.%N)
stat() { local h=$1; python3 - "$h" <<PY
import subprocess, statistics, sys, time
ts = []
for _ in range(30):
    t = time.perf_counter()
    subprocess.run(["nsenter", "--net=/run/netns/" + sys.argv[1], "--mount=$PIN/" + sys.argv[1] + ".mnt", "--", "$BIN/ftcctl", "status", "--rig", "ls", "--json"], capture_output=True, check=True)
    ts.append((time.perf_counter() - t) * 1e3)
print("%.1f" % statistics.median(ts))
PY
}
sa=$(stat $A); sb=$(stat $B)
python3 -c "
import json; r=json.loads('$r'); rig=($k1-$k0)/($t1-$t0)
print()
print('| figure | value |'); print('|---|---|')
print('| lockstep rig, cycles/s during the read | %.0f |' % rig)
print('| telemetry frames/s read by a Python client on B (JSON) | %.0f (%.0f %% of the rig) |' % (r['telemetry_per_s'], 100*r['telemetry_per_s']/rig))
print('| bridge status over zenoh (Python get on B → A queryable → bridge), p50 / p99 µs | %.0f / %.0f |' % (r['rtt_p50_us'], r['rtt_p99_us']))
print('| ftcctl status on A (local), median ms per process | $sa |')
print('| ftcctl status on B (through both gateways), median ms per process | $sb |')
"
