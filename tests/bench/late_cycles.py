"""What held each late cycle of a run, from the kernel's own trace of it (tests/bench/two_hosts.sh
with TRACE=1 records one for each remote run on the gateways' defaults, the cycle over UDP): for
every cycle the bridge flagged late or missed, what each CPU did from the previous latch to the
next.

  late_cycles.py RUN_DIR FTRACE_TEXT PERIOD_US   → Markdown on stdout

A cycle is put down to the first of these that the trace shows inside its window:
  - "CPU n's timer fired late": a timer the loop slept on came late; with no event at all on
    that CPU meanwhile, the hypervisor did not run that vCPU (steal time); else the CPU ran
    with its timer interrupt held back;
  - "vCPU n absent": a thread of the cycle's path woken for CPU n waited while it idled;
  - "COMM held CPU n": a thread outside the rig's real-time ones (SCHED_OTHER, e.g. kdamond)
    kept the CPU while a thread of the cycle's path woken on it waited: under `Dynamic Preempt:
    none` a kernel thread is not preempted until it yields;
  - "queued behind the rig's own threads": a thread of the cycle's path waited for the CPU
    behind other real-time threads (the gateways' other threads, the plant);
  - "nothing on the machine": none of these; the time went in the software.
"""
import csv, json, re, sys
from collections import defaultdict

LINE = re.compile(r"\s*(.+?)-(\d+)\s+\[(\d+)\]\s+\S+\s+([\d.]+): (\w+): (.*)")
SWITCH = re.compile(r"prev_comm=(.+?) prev_pid=(\d+) prev_prio=(\d+) prev_state=(\S+) ==> next_comm=(.+?) next_pid=(\d+) next_prio=(\d+)")
WAKEUP = re.compile(r"comm=(.+?) pid=(\d+) prio=(\d+) target_cpu=(\d+)")
TIMER_START = re.compile(r"hrtimer=(\S+) function=\S+ expires=(\d+)")
TIMER_FIRED = re.compile(r"hrtimer=(\S+) ")
# A timer the loop slept on that fires this late held it.
ABSENT_US = 150
# How long before a window the timers that may fire in it are looked for (s).
ARMED_S = 0.02
# A wait for the CPU this long is a hold.
HELD_US = 150
# The threads of the cycle's path: the bridge, the controller, and the gateways' cycle threads
# (gateway/src/main.rs names them by direction and stream).
CYCLE_PATH = {"hw-bridge", "controller-svc", "out encoder", "in torque", "in encoder"}


def late_cycles(run):
    with open(f"{run}/trace.csv") as f:
        return [int(r["cycle"]) for r in csv.DictReader(f) if "late" in r["flags"] or "missed" in r["flags"]]


def stamps(run, cycles):
    """Each cycle's latch, B's torque send and the bridge's drive (ns, CLOCK_MONOTONIC)."""
    from mcap.reader import make_reader
    field = {"/encoder": ("latch", "t_latch_ns"), "/torque": ("sent", "t_sent_ns"), "/drive": ("drove", "t_sent_ns")}
    want, out = set(cycles), defaultdict(dict)
    with open(f"{run}/run.mcap", "rb") as f:
        for _, ch, m in make_reader(f).iter_messages(topics=list(field)):
            x = json.loads(m.data)
            if x["cycle"] in want:
                key, name = field[ch.topic]
                out[x["cycle"]][key] = x[name]
    return out


def events(path, windows):
    """The trace's events inside any of `windows` ([(start_s, end_s)] of one length, sorted), per
    window, with the timers armed in the `ARMED_S` before each (a sleep that ends in the window
    began earlier)."""
    got = [[] for _ in windows]
    if not windows:
        return got
    last, lo = windows[-1][1], 0
    with open(path, errors="replace") as f:
        for line in f:
            m = LINE.match(line)
            if not m:
                continue
            t = float(m.group(4))
            if t > last:
                break
            while lo < len(windows) and windows[lo][1] < t:
                lo += 1  # the trace is in time order: a window that ended stays ended
            i = lo
            while i < len(windows) and windows[i][0] - ARMED_S <= t:
                a, b = windows[i]
                if a <= t <= b or m.group(5) == "hrtimer_start":
                    got[i].append((t, int(m.group(3)), m.group(5), m.group(6), m.group(1)))
                i += 1
    return got


def shares(timeline, a, b):
    """Who ran on a CPU between `a` and `b` (s), from its switches [(t, comm, prio)], in µs."""
    got = defaultdict(float)
    for i, (t, comm, prio) in enumerate(timeline):
        until = timeline[i + 1][0] if i + 1 < len(timeline) else b
        lo, hi = max(t, a), min(until, b)
        if hi > lo:
            got[(comm, prio)] += (hi - lo) * 1e6
    return got


def judge(evs, start, end):
    """What held the window's loop: the first cause the events show (see the module's text)."""
    seen, started, ready, timeline, causes = {}, {}, {}, defaultdict(list), []
    queued = defaultdict(float)  # who the cycle's threads waited behind, µs in all
    work = {}  # a kworker's last work item
    for t, cpu, ev, rest, comm in evs:
        gap = (t - seen.get(cpu, start)) * 1e6
        if t >= start:
            seen[cpu] = t
        if ev == "hrtimer_start":
            h = TIMER_START.match(rest)
            if h:
                started[h.group(1)] = int(h.group(2)) / 1e9
        elif ev == "hrtimer_expire_entry":
            h = TIMER_FIRED.match(rest)
            due = h and started.pop(h.group(1), None)
            late = (t - due) * 1e6 if due else 0.0
            if late >= ABSENT_US:
                why = "no event on it meanwhile: the vCPU was not running" if gap >= 0.8 * late else "its timer interrupt held back"
                causes.append((0, late, f"CPU {cpu}'s timer fired {late:.0f} µs late ({why})", "a CPU's timer fired late", None))
        elif ev == "sched_wakeup":
            w = WAKEUP.match(rest)
            if w and w.group(1) in CYCLE_PATH:
                ready[w.group(2)] = (t, int(w.group(4)))
        elif ev == "workqueue_execute_start":
            work[comm] = rest.split("function ")[-1].strip()
        elif ev == "sched_switch":
            s = SWITCH.match(rest)
            if s:
                switched(s, t, cpu, (timeline, ready, queued, causes))
    for since, cpu in ready.values():  # still waiting at the window's end
        waited(shares(timeline[cpu], since, end), cpu, queued, causes)
    if queued:
        (comm, _), us = max(queued.items(), key=lambda x: x[1])
        if us >= HELD_US / 3:
            causes.append((2, us, f"the cycle's threads queued {sum(queued.values()):.0f} µs behind the rig's "
                           f"other threads ({comm}: {us:.0f} µs)", "queued behind the rig's other threads", None))
    if not causes:
        return ("nothing on the machine", "nothing on the machine")
    _, _, text, label, holder = min(causes, key=lambda c: (c[0], -c[1]))
    return (f"{text} (its work: {work[holder]})", label) if holder in work else (text, label)


def switched(s, t, cpu, books):
    """A switch on `cpu` at `t`: the CPU's timeline, and the wait it ends or begins."""
    timeline, ready, queued, causes = books
    if not timeline[cpu]:
        timeline[cpu].append((t, s.group(1), int(s.group(3))))
    timeline[cpu].append((t, s.group(5), int(s.group(7))))
    if s.group(6) in ready:
        since = ready.pop(s.group(6))[0]
        waited(shares(timeline[cpu], since, t), cpu, queued, causes)
    if s.group(1) in CYCLE_PATH and s.group(4).startswith("R"):  # preempted or yielded: still ready
        ready[s.group(2)] = (t, cpu)


def waited(ran, cpu, queued, causes):
    """A cycle thread's wait for CPU `cpu`, by who ran meanwhile (`ran`, µs each)."""
    for (comm, prio), us in ran.items():
        if comm in CYCLE_PATH:
            continue  # the path itself: the bridge and the controller take turns by design
        if comm.startswith("swapper"):
            if us >= HELD_US:
                causes.append((0, us, f"vCPU {cpu} absent: a cycle thread woken for it waited {us:.0f} µs while it idled", "a vCPU absent", None))
        elif prio >= 100:
            if us >= HELD_US:
                causes.append((1, us, f"{comm} held CPU {cpu} {us:.0f} µs while a cycle thread waited", f"{comm} held a CPU", comm))
        else:
            queued[(comm, prio)] += us


def main():
    run, trace, period_us = sys.argv[1], sys.argv[2], float(sys.argv[3])
    cycles = late_cycles(run)
    st = stamps(run, cycles)
    rows = [(k, st[k]) for k in cycles if "latch" in st.get(k, {})]
    # From the previous cycle's latch (a late torque can be the last cycle's) to the next latch;
    # in the cycles' order, which is the latches' (`events` needs them sorted).
    windows = [(s["latch"] / 1e9 - period_us / 1e6, s["latch"] / 1e9 + period_us / 1e6) for _, s in rows]
    verdict = [judge(e, *w) if e else ("no trace for this window",) * 2 for e, w in zip(events(trace, windows), windows)]
    print("| late cycle | B sent the torque, µs after the latch | the bridge drove, µs after the latch | what held it |")
    print("|---|---|---|---|")
    counts = defaultdict(int)
    for i, (k, s) in enumerate(rows):
        us = lambda key: "%.0f" % ((s[key] - s["latch"]) / 1e3) if key in s else "–"
        print(f"| {k} | {us('sent')} | {us('drove')} | {verdict[i][0]} |")
        counts[verdict[i][1]] += 1
    print("\n" + "; ".join(f"{n} × {what}" for what, n in sorted(counts.items(), key=lambda x: -x[1])) if rows else "no late cycle")


if __name__ == "__main__":
    if len(sys.argv) < 4:
        sys.exit(__doc__)
    main()
