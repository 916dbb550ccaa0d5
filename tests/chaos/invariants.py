"""The chaos campaign's far end of the link (a network namespace) and its invariants.

Each row of the table is one invariant, read from what the rig wrote (report.json, trace.csv,
run.mcap through MCAP's own Python library) against the campaign's event log (events.json).
"""

import csv
import bisect
import json
import math
import os
import re
import subprocess
import sys
import time
from pathlib import Path

from mcap.reader import make_reader

# hw-bridge's stop causes (shared/src/monitor/deadline.rs, StopCause::CODES).
CODES = {"controller_missing", "non_finite_torque", "plant_fault", "following_error", "joint_limit",
         "velocity_limit", "operator", "plant_lost", "planned"}
SAFE_STOP, HOLD = 4, 1  # DriveFrame status bits (shared/src/ipc/frames.rs)
RATE = 500


class Link:
    """A veth pair into network namespace ftcchaosN; the gateway listens on this side, a zenoh
    reader (listener.py) on the far side counts the telemetry it gets. `cut` takes this side down."""

    def __init__(self, n):
        self.ns, self.a, self.b = f"ftcchaos{n}", f"fcha{n}", f"fchb{n}"
        self.endpoint = f"tcp/10.79.{n}.1:7447"
        self.reader = None

    @staticmethod
    def make(seed):
        n = seed % 200
        link = Link(n)
        link.close()
        try:
            for cmd in (["ip", "netns", "add", link.ns], ["ip", "link", "add", link.a, "type", "veth", "peer", "name", link.b],
                        ["ip", "link", "set", link.b, "netns", link.ns], ["ip", "addr", "add", f"10.79.{n}.1/24", "dev", link.a],
                        ["ip", "link", "set", link.a, "up"], ["ip", "-n", link.ns, "addr", "add", f"10.79.{n}.2/24", "dev", link.b],
                        ["ip", "-n", link.ns, "link", "set", link.b, "up"], ["ip", "-n", link.ns, "link", "set", "lo", "up"]):
                subprocess.run(cmd, check=True, capture_output=True)
        except (subprocess.CalledProcessError, FileNotFoundError) as e:
            print(f"no network namespace ({e}): the link events are skipped", file=sys.stderr)
            link.close()
            return None
        return link

    def listen(self, out, rig):
        script = Path(__file__).with_name("listener.py")
        self.log = Path(out) / "listener.jsonl"
        self.reader = subprocess.Popen(["ip", "netns", "exec", self.ns, sys.executable, str(script), self.endpoint, rig, str(self.log)],
                                       stdout=subprocess.DEVNULL, stderr=open(Path(out) / "listener.err", "w"))

    def cut(self, seconds):
        subprocess.run(["ip", "link", "set", self.a, "down"], check=True)
        time.sleep(seconds)
        subprocess.run(["ip", "link", "set", self.a, "up"], check=True)

    def close(self):
        if self.reader:
            self.reader.kill()
            self.reader.wait()
        subprocess.run(["ip", "link", "del", self.a], capture_output=True)
        subprocess.run(["ip", "netns", "del", self.ns], capture_output=True)


def messages(path):
    """The JSON messages of run.mcap by topic, each a dict with `cycle`."""
    out = {}
    with open(path, "rb") as f:
        for _, channel, message in make_reader(f).iter_messages(log_time_order=False):
            if channel.message_encoding == "json":
                out.setdefault(channel.topic, []).append(json.loads(message.data))
    return out


def num(v):
    return float("nan") if v == "NaN" else float(v)


def expected_stop(e):
    """The stop causes an event must cause one of, if any. A restarted plant-sim starts a new arm
    at its initial state: the bridge sees it as a lost plant, or, when it came back within
    `plant_lost_cycles`, as a following error."""
    if e["kind"] == "kill":
        return {"controller_missing"} if e["target"] == "controller-svc" else {"plant_lost", "following_error"}
    if e["kind"] == "freeze" and e["target"] == "controller-svc":
        return {"controller_missing"}
    if e["kind"] == "freeze" and e["target"] == "plant-sim" and e["ms"] >= 150:
        return {"plant_lost"}
    return None


def stall_first(s, stalled):
    """The stop began inside a stall the bridge saw before its first missed cycle (or, for a stop
    of another kind, at it): the machine held the bridge or the plant. A controller held by
    anything else is missed without a stall."""
    k = s.get("first_missed", s["cycle"])
    return any(c in stalled for c in range(k - 2, k + 1))


def held_at(stops, k):
    """The stop open over cycle k, if any."""
    for s in stops:
        if s["cycle"] <= k and (s.get("recovered_at") is None or s["recovered_at"] >= k):
            return s
    return None


def stops_caused(log, stops, beyond, stalled):
    """Every trip-causing event matched, in order, to the first later stop of its cause; an event
    that came while a stop was already open is explained by it, and a plant-sim kill whose new arm
    started within the trip (no cycle beyond it in the next 3 s) needs none. A stop of another
    cause that began inside a stall after the event explains it too (`stall_first`): the machine
    held the bridge, and the first trip to fire names the stop (counted apart)."""
    missing, matched, other, last = [], 0, 0, -1
    for e in log:
        cause = expected_stop(e)
        if not cause or not e.get("done") or e.get("cycle") is None:
            continue
        k = e["cycle"]
        hit = next((i for i, s in enumerate(stops) if i > last and s["code"] in cause and k - 5 <= s["cycle"] <= k + 3 * RATE), None)
        within = e["target"] == "plant-sim" and not any(k <= c <= k + 3 * RATE for c in beyond)
        first = next((s for s in stops if k - 5 <= s["cycle"] <= k + 3 * RATE), None)
        if hit is not None:
            last, matched = hit, matched + 1
        elif first is not None and stall_first(first, stalled):
            other += 1
        elif held_at(stops, k) is None and not within:
            missing.append(f"{e['kind']} {e['target']} at cycle {k}")
    return matched, other, missing


def check_stops(rows, deadline, log, drive, beyond, stalled):
    stops = deadline["safe_stop_events"]
    matched, other, missing = stops_caused(log, stops, beyond, stalled)
    rows.append(("every kill and freeze that must trip is a safe stop of its cause, in order", not missing,
                 f"{matched} matched; {other} stopped first by another cause inside a stall"
                 + (f"; missing: {missing[:5]}" if missing else "")))
    bad = [s for s in stops if s["code"] not in CODES or not s["cause"]]
    total = sum(deadline["safe_stops_by_code"].values())
    rows.append(("no safe stop without a cause", not bad and total == deadline["safe_stops"],
                 f"{deadline['safe_stops']} stops, by code {deadline['safe_stops_by_code']}"))
    open_ = [s for s in stops[:-1] if s.get("recovered_at") is None]
    last = stops[-1] if stops else None
    held = last is not None and last.get("recovered_at") is None
    rows.append(("every stop recovered (auto), or the last is still held with its reason", not open_,
                 f"{len(stops) - len(open_) - int(held)} recovered" + (f"; the last held: {last['cause']}" if held else "")))
    status = {d["cycle"]: int(d["status"]) for d in drive}
    absent = [s["cycle"] for s in stops if not any(status.get(k, 0) & SAFE_STOP for k in range(s["cycle"], s["cycle"] + 3))]
    rows.append(("every safe stop of the report is in run.mcap (drive status)", not absent,
                 f"{len(stops) - len(absent)} of {len(stops)}" + (f"; not at {absent[:5]}" if absent else "")))


def check_switches(rows, log, tele, rate=RATE):
    switches = [(t["cycle"], t["controller"], t["switch_transfer"]) for t in tele if t["switch_from"]]
    missing, at = [], -1
    for e in log:
        if e["kind"] != "switch" or not e.get("done") or e.get("cycle") is None:
            continue
        if "already" in e.get("answer", ""):
            continue
        want = "hard" if e["hard"] else "bumpless"
        hit = next((i for i, (k, law, how) in enumerate(switches) if i > at and law == e["law"] and how == want and e["cycle"] <= k <= e["cycle"] + 3 * rate), None)
        if hit is None:
            missing.append(f"{e['law']} {want} at {e['cycle']}")
        else:
            at = hit
    done = sum(e["kind"] == "switch" and e.get("done", False) for e in log)
    rows.append(("every switch made is in run.mcap, in order, with its transfer", not missing,
                 f"{done} made, {len(switches)} in the telemetry" + (f"; missing {missing[:5]}" if missing else "")))


def check_faults(rows, log, plant, rate=RATE):
    """The plant's frames carry the actuator faults acting on each joint (`actuator_faults_j`):
    an injection is seen when the count on its joint rises by one within 2 s of the request (from
    the last frame at or before the cycle the rig was at when it was asked), a clear when it falls
    to zero. A plant-sim killed within that window restarts with the config's faults only: a live
    fault it took with it is counted apart, not judged. `rate`: the rig's cycles per second of wall
    time (a lockstep rig runs faster than its clock)."""
    acting = sorted((p["cycle"], [int(p[f"actuator_faults_{j}"]) for j in (1, 2, 3)]) for p in plant)
    cycles = [k for k, _ in acting]
    kills = [e["at"] for e in log if e["kind"] == "kill" and e["target"] == "plant-sim" and e.get("done")]
    seen, lost, missing, delays = 0, 0, [], []
    for e in log:
        if e["kind"] not in ("fault", "clear") or not e.get("done") or e.get("cycle") is None:
            continue
        j, k0 = e["joint"] - 1, e["cycle"]
        i = max(bisect.bisect_right(cycles, k0) - 1, 0)
        before = acting[i][1][j] if acting else 0
        want = before + 1 if e["kind"] == "fault" else 0
        # A clear with nothing left (its plant restarted) is seen at once: the count stays zero.
        hit = next((k for k, n in acting[i:] if k <= k0 + 2 * rate and n[j] == want), None)
        if hit is not None:
            seen += 1
            delays.append(max(hit - k0, 0))
        elif any(e["at"] - 1 <= t <= e["at"] + 2 for t in kills):
            lost += 1
        else:
            missing.append(f"{e['kind']} joint {j + 1} at cycle {k0} (count {before}, wanted {want})")
    delays.sort()
    median = delays[len(delays) // 2] if delays else None
    rows.append(("every fault injected and cleared shows in run.mcap (the plant's actuator_faults)", not missing,
                 f"{seen} seen (median {median} cycles after the request's status cycle), {lost} lost with a plant-sim kill"
                 + (f"; not seen {missing[:3]}" if missing else "")))


def beyond_trip(run, limit_rad):
    """The trace's cycles outside safe stops whose true |q - q_d| is beyond the trip: (cycle,
    error, flagged stall, stretch); the rows judged, the worst error outside stalls, and the cycles
    flagged `stall` (the machine held the bridge, or its latch was stale). A stretch
    numbers the rows beyond the trip between two rows that are not: a missed cycle has no row, so
    it does not end a stretch."""
    with open(run / "trace.csv") as f:
        r = csv.reader(f)
        col = {n: i for i, n in enumerate(next(r))}
        q = [(col[f"q_true_{j}"], col[f"q_des_{j}"]) for j in (1, 2, 3)]
        out, worst, judged, stretch, stalled = [], 0.0, 0, 0, set()
        for row in r:
            flags = row[col["flags"]]
            if "stall" in flags:
                stalled.add(int(row[0]))
            if "safe_stop" in flags or "rejoin" in flags:
                stretch += 1
                continue
            judged += 1
            err = max(abs(num(row[a]) - num(row[b])) for a, b in q)
            if "stall" not in flags:
                worst = max(worst, err)
            if err > limit_rad + 0.005:
                out.append((int(row[0]), err, "stall" in flags, stretch))
            else:
                stretch += 1
    return out, worst, judged, stalled


def check_tracking(rows, beyond, stops, drive, efforts):
    """A cycle beyond the trip outside a safe stop is allowed only inside a stall (the machine
    held the bridge, or a restarted plant-sim's new arm had not been latched yet) that ends in a
    safe stop within 3 cycles: the bridge caught it at its first fresh latch."""
    (cycles, worst, judged, _), starts = beyond, sorted(s["cycle"] for s in stops)
    runs = []
    for k, err, stall, stretch in cycles:
        if runs and runs[-1][4] == stretch:
            runs[-1] = (runs[-1][0], k, max(runs[-1][2], err), runs[-1][3] and stall, stretch)
        else:
            runs.append((k, k, err, stall, stretch))
    caught = [r for r in runs if r[3] and any(r[1] <= c <= r[1] + 3 for c in starts)]
    loose = [r for r in runs if r not in caught]
    rows.append(("true |q - q_d| within the following-error trip outside safe stops, or caught by the bridge after a stall",
                 not loose, f"{judged} rows judged, worst {worst:.4f} rad outside stalls; {len(caught)} stalls beyond the trip, each "
                 f"ended by a safe stop within 3 cycles (worst {max([0.0] + [r[2] for r in caught]):.3f} rad)"
                 + (f"; not caught: {[(a, b, round(e, 3)) for a, b, e, _, _ in loose[:4]]}" if loose else "")))
    bad, held, streak, worst_tau = 0, 0, 0, 0.0
    for d in sorted(drive, key=lambda d: d["cycle"]):
        tau = [num(d[f"tau_applied_{j}"]) for j in (1, 2, 3)]
        st = int(d["status"])
        if any(not math.isfinite(t) or abs(t) > e + 1e-9 for t, e in zip(tau, efforts)):
            bad += 1
        if st & SAFE_STOP and any(t != 0.0 for t in tau):
            bad += 1
        worst_tau = max([worst_tau] + [abs(t) for t in tau if math.isfinite(t)])
        streak = streak + 1 if st & HOLD and not st & SAFE_STOP else 0
        held = max(held, streak)
    rows.append(("applied τ finite, within the effort limits, zero in safe stop; no hold beyond max_hold_cycles",
                 bad == 0 and held <= 2, f"{len(drive)} drive frames, worst |τ| {worst_tau:.1f} N·m, longest hold {held}"))


def check_memory(rows, rss):
    grew = []
    for proc, samples in rss.items():
        first = next(((t, kb) for t, kb in samples if t >= samples[0][0] + 60), None)
        if first is None or samples[-1][0] - first[0] < 20:
            continue
        growth = samples[-1][1] / first[1] - 1
        grew.append((growth, proc))
    worst = max(grew) if grew else (0.0, "none sampled long enough")
    rows.append(("no service's RSS grows more than 5 % after its first minute", worst[0] <= 0.05,
                 f"{len(grew)} processes judged; worst {worst[0] * 100:+.1f} % ({worst[1]})"))


def check_leftovers(rows, before, now):
    for _ in range(50):
        new = sorted(now() - before)
        if not new:
            break
        time.sleep(0.1)
    rows.append(("no leftover shared memory or iceoryx2 files after the rig ends", not new,
                 f"{len(new)} new" + (f": {new[:4]}" if new else "")))


def check_exits(rows, log, up_code, up_want=0, name="exit codes as documented (up 0; verbs 0, or 1 with a reason; a bad reload 1)"):
    bad = [e for e in log if "exit" in e and (e["exit"] not in (0, 1) or (e["exit"] == 1 and not e.get("answer")))]
    bad_reload = [e for e in log if e["kind"] == "reload" and not e["good"] and e.get("exit") != 1]
    good_reload = [e for e in log if e["kind"] == "reload" and e["good"] and e.get("exit") != 0]
    refused = sum(e.get("exit") == 1 for e in log)
    rows.append((name, up_code == up_want and not bad and not bad_reload,
                 f"up {up_code}; {refused} verbs refused with a reason; bad reloads {sum(e['kind'] == 'reload' and not e['good'] for e in log)}, good reloads refused {len(good_reload)}"))


def check_link(rows, rig, log, stops, stalled):
    """No safe stop within a second after a link cut or a gateway's death, unless an event that
    trips explains it, or it began inside a stall the bridge saw first (`stall_first`): the machine
    held it, which the stall rows judge (counted apart). A rig held by the link would show the
    controller's answers missed without a stall of the bridge."""
    cuts = [e for e in log if e["kind"] in ("cut", "gateway") and e.get("done")]
    caused = [e for e in log if expected_stop(e) or e["kind"] in ("freeze", "stress", "fault", "switch")]
    near, machine = [], []
    for e in cuts:
        if e.get("cycle") is None:
            continue
        k = e["cycle"]
        for s in stops:
            if k <= s["cycle"] <= k + RATE and not any(c.get("cycle") is not None and c["cycle"] - 5 <= s["cycle"] <= c["cycle"] + 3 * RATE for c in caused):
                (machine if stall_first(s, stalled) else near).append(s["cycle"])
    # The far reader's log (a check-only pass has no link of its own, but the campaign's log).
    heard = Path(rig.out) / "listener.jsonl"
    got = 0
    if heard.exists():
        lines = [json.loads(l) for l in open(heard) if l.strip()]
        last_cut = max((e["at"] for e in cuts), default=0)
        got = sum(l["count"] for l in lines if l["t"] > last_cut + 5)
    ok = not near and (got > 0 or not heard.exists())
    rows.append(("the link's cuts and the gateway's deaths never hold the rig; the far reader resumes", ok,
                 f"{len(cuts)} link events, unexplained stops near them {near[:5]}, inside a stall {machine[:5]}; "
                 f"telemetry at the far end after the last: {got}"))


def check(rig, log, up_code, before, now):
    rows = []
    run = rig.run
    report = json.loads((run / "report.json").read_text())
    deadline = report["deadline"]
    msgs = messages(run / "run.mcap")
    drive, tele, plant = msgs.get("/drive", []), msgs.get("/telemetry", []), msgs.get("/plant", [])
    beyond = beyond_trip(run, trip_limit(run))
    check_exits(rows, log, up_code)
    check_stops(rows, deadline, log, drive, [c for c, _, _, _ in beyond[0]], beyond[3])
    check_switches(rows, log, tele)
    check_faults(rows, log, plant)
    check_tracking(rows, beyond, deadline["safe_stop_events"], drive, efforts(run))
    check_memory(rows, rig.rss)
    check_link(rows, rig, log, deadline["safe_stop_events"], beyond[3])
    check_leftovers(rows, before, now)
    return rows


def trip_limit(run):
    """The run's following-error trip (rad), from its config."""
    cfg = (run / "config.toml").read_text()
    return next((float(l.split("=")[1].split("#")[0]) for l in cfg.splitlines() if l.strip().startswith("following_error_rad")), 0.1)


def efforts(run):
    """The URDF's effort limits (N·m), joint by joint."""
    cfg = (run / "config.toml").read_text()
    urdf = re.search(r'urdf\s*=\s*"([^"]+)"', cfg).group(1)
    path = Path(urdf) if Path(urdf).is_absolute() else run / urdf
    text = path.read_text()
    return [float(x) for x in re.findall(r'effort="([^"]+)"', text)][:3]


def table(rows, log, out):
    kinds = {}
    for e in log:
        key = e["kind"] + (f" ({e['phase']})" if e.get("phase") else "") + ("" if e.get("done") else " (not done)")
        kinds[key] = kinds.get(key, 0) + 1
    deadline = json.loads((Path(out) / "run" / "report.json").read_text())["deadline"]
    lines = ["| invariant | holds | figures |", "|---|---|---|"]
    lines += [f"| {name} | {'yes' if ok else 'NO'} | {detail} |" for name, ok, detail in rows]
    lines += ["", f"events by kind: {json.dumps(kinds, sort_keys=True)}",
              f"safe stops by cause: {json.dumps(deadline['safe_stops_by_code'], sort_keys=True)}",
              f"deadline: {deadline['cycles']} cycles, {deadline['missed']} missed, {deadline['late']} late, stalls {deadline.get('stalls', {}).get('count', '?')}"]
    text = "\n".join(lines)
    print(text)
    (Path(out) / "invariants.md").write_text(text + "\n")
    return 0 if all(ok for _, ok, _ in rows) else 1
