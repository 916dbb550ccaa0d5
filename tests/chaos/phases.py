"""The campaign's short phases after its real-time run, each on a rig of its own.

  bridge    a real-time rig whose hw-bridge, the run's clock, is SIGKILLed: `up` does not restart
            it; the plant's drive watchdog brakes, `up` exits 1 naming the bridge and writes the
            partial run, and run.mcap ends in the drives' safe state.
  lockstep  a lockstep rig under its own seeded events (kills, freezes, switches, faults, reloads):
            it loses no frame, every switch and fault is in run.mcap, and the run completes.

Each returns its invariant rows (name, holds, figures) and its events for the table's counts.
"""

import json
import os
import random
import re
import signal
import subprocess
import time
from pathlib import Path

import invariants

NO_DRIVE = 1  # PlantFrame flags (shared/src/ipc/frames.rs, plant_flags)


def wait_cycle(rig, at_least, timeout=60):
    """The rig's cycle once it is at `at_least` or beyond (None if its `up` ended or time ran out)."""
    deadline = time.time() + timeout
    while time.time() < deadline and rig.up.poll() is None:
        k = rig.cycle()
        if k is not None and k >= at_least:
            return k
        time.sleep(0.1)
    return None


def named(text, service):
    """`up`'s failure names the dead service, how it died, and where the partial run went."""
    return re.search(rf"ftcctl: {service} \(pid \d+\) failed: killed by SIGKILL", text) is not None \
        and "the rig was stopped and the partial run written to" in text


def bridge(rig, config):
    """Kills the bridge of a real-time rig (the campaign's `Rig`, phase "bridge") 4 s into its run
    (`up --restart on-failure`, which restarts the other two only); returns the event with `up`'s
    exit code."""
    rig.up = subprocess.Popen([str(rig.bin / "ftcctl"), "up", "--config", str(config), "--mode", "realtime", "--rig",
                               rig.name, "--duration", "30", "--restart", "on-failure", "--verbose", "--out", str(rig.run)],
                              stdout=open(rig.out / "bridge-up.log", "w"), stderr=subprocess.STDOUT)
    k = wait_cycle(rig, 2000)
    pid = rig.pid("hw-bridge") if k is not None else None
    if pid:
        os.kill(pid, signal.SIGKILL)
    try:
        code = rig.up.wait(timeout=60)
    except subprocess.TimeoutExpired:
        rig.up.kill()
        code = rig.up.wait()
    return {"kind": "kill", "target": "hw-bridge", "phase": "bridge", "cycle": k, "done": pid is not None, "exit": code}


def bridge_rows(out, event):
    """The bridge phase's rows, from its event and the files it left."""
    run, k, code = Path(out) / "bridge", event["cycle"], event["exit"]
    text = (Path(out) / "bridge-up.log").read_text()
    said = named(text, "hw-bridge")
    plant = json.loads((run / "plant.json").read_text()) if (run / "plant.json").exists() else {}
    trips = plant.get("drive_watchdog_trips")
    drive, frames = [], []
    if (run / "run.mcap").exists():
        msgs = invariants.messages(run / "run.mcap")
        drive, frames = msgs.get("/drive", []), msgs.get("/plant", [])
    last_drive = max((d["cycle"] for d in drive), default=-1)
    after = [p for p in frames if p["cycle"] > last_drive + 1]
    coasting = all(int(p["flags"]) & NO_DRIVE for p in after)
    braked = bool(after) and (int(after[-1]["locked"]) != 0 or trips == 1)
    near = k is not None and last_drive >= k - invariants.RATE
    rows = [("a killed hw-bridge: up exits 1 naming it, not restarted; the partial run written",
             event["done"] and code == 1 and said,
             f"killed at cycle {k}; up {code}" + ("" if said else f"; up said: {text[-300:]!r}")),
            ("... the plant coasts without drive frames until its watchdog brakes; run.mcap ends there, in the drives' safe state",
             near and bool(after) and coasting and braked,
             f"last drive frame {last_drive}, {len(after)} plant frames after it (all without drive: {coasting}), "
             f"watchdog trips {trips}, arm locked at the end: {bool(after) and int(after[-1]['locked']) != 0}")]
    return rows


LOCKSTEP_KINDS = ["freeze", "switch", "fault", "reload"]


def timeline(rng, kinds, pool, span, gap, draw, clear_scale=1.0):
    """Seeded events from `span`'s start to its end, `gap` apart (uniform): each of `kinds` once
    first, in a shuffled order, then drawn from `pool`; each fault's clear after its
    `clear_after_s` × `clear_scale`. The campaign and the lockstep phase draw theirs so."""
    first = kinds[:]
    rng.shuffle(first)
    events, t = [], span[0]
    while t < span[1]:
        kind = first.pop() if first else rng.choice(pool)
        events.append({"t": round(t, 3), "kind": kind, **draw(rng, kind)})
        t += rng.uniform(*gap)
    for e in list(events):
        if e["kind"] == "fault":
            events.append({"t": round(e["t"] + e["clear_after_s"] * clear_scale, 3), "kind": "clear", "joint": e["joint"]})
    return sorted(events, key=lambda e: e["t"])


def lockstep_schedule(seed, seconds, draw):
    """The lockstep phase's events on its wall clock (drawn as the real-time campaign draws
    them, faults cleared four times sooner), and a SIGKILL of controller-svc at its end: in
    lockstep a dead child ends the run (`up` restarts children in real time only)."""
    events = timeline(random.Random(seed + 1000), LOCKSTEP_KINDS, LOCKSTEP_KINDS, (2.0, seconds - 2), (0.4, 1.2), draw, 0.25)
    return events + [{"t": float(seconds), "kind": "kill", "target": "controller-svc"}]


def lockstep(rig, config, events, act):
    """Runs a lockstep `up` (long enough to outlast `events`) under `events`, carried out by
    `act`; returns what happened to each and `up`'s exit code."""
    log_path = rig.out / "lockstep-up.log"
    rig.up = subprocess.Popen([str(rig.bin / "ftcctl"), "up", "--config", str(config), "--mode", "lockstep", "--rig",
                               rig.name, "--duration", "80000", "--quiet", "--out", str(rig.run)],
                              stdout=open(log_path, "w"), stderr=subprocess.STDOUT)
    if wait_cycle(rig, 1) is None:
        return [], rig.up.wait()
    t0, log = time.time(), []
    for e in events:
        while time.time() - t0 < e["t"]:
            time.sleep(0.01)
        cycle = rig.cycle()
        log.append({**e, "phase": "lockstep", "cycle": cycle, **act(rig, e), "at": round(time.time() - t0, 3)})
    try:
        code = rig.up.wait(timeout=60)
    except subprocess.TimeoutExpired:
        rig.up.kill()
        code = rig.up.wait()
    return log, code


def lockstep_rows(rig, log, code, text):
    """The final kill's defined reaction (exit 1 naming controller-svc, the partial run written),
    no frame lost up to it, the true error within the trip outside safe stops, every switch and
    fault in run.mcap."""
    if not log:
        return [("a lockstep rig under chaos", False, f"it did not start (up {code}): {text[-300:]!r}")]
    rows = []
    killed = log[-1]
    said = named(text, "controller-svc")
    rows.append(("lockstep: a killed controller-svc ends the run, exit 1 naming it; the partial run written", code == 1 and said,
                 f"up {code} after {len(log)} events" + ("" if said else f"; up said: {text[-300:]!r}")))
    msgs = invariants.messages(rig.run / "run.mcap") if (rig.run / "run.mcap").exists() else {}
    drive, tele, plant = msgs.get("/drive", []), msgs.get("/telemetry", []), msgs.get("/plant", [])
    last = max((d["cycle"] for d in drive), default=-1)
    # A lockstep run loses no frame: every cycle up to the last has its drive frame.
    whole = len({d["cycle"] for d in drive}) == last + 1
    rows.append(("lockstep: run.mcap holds every cycle up to the kill, none lost", whole and killed.get("cycle") is not None
                 and last >= killed["cycle"], f"{len(drive)} drive frames, cycles 0…{last}; status said {killed.get('cycle')} at the kill"))
    beyond, worst, judged, _ = invariants.beyond_trip(rig.run, invariants.trip_limit(rig.run)) if (rig.run / "trace.csv").exists() else ([None], 0, 0, None)
    rows.append(("lockstep: true |q - q_d| within the following-error trip outside safe stops", not beyond,
                 f"{judged} rows judged, worst {worst:.4f} rad; beyond it: {[b[:2] for b in beyond[:3]]}"))
    # The windows the checks allow a request, in cycles: lockstep runs many a second of wall time.
    timed = [e for e in log if e.get("cycle") is not None]
    span = timed[-1]["at"] - timed[0]["at"] if len(timed) > 1 else 0
    rate = max(invariants.RATE, (timed[-1]["cycle"] - timed[0]["cycle"]) / span) if span > 0 else invariants.RATE
    sub = []
    invariants.check_exits(sub, log[:-1], code, 1, "exit codes as documented (up 1 after the kill; verbs 0, or 1 with a reason; a bad reload 1)")
    invariants.check_switches(sub, log, tele, rate)
    invariants.check_faults(sub, log, plant, rate)
    rows += [(f"lockstep: {name}", ok, figures) for name, ok, figures in sub]
    return rows
