"""A seeded chaos campaign against a real-time ftc rig, then a bridge killed and a lockstep rig
(tests/chaos/run.sh runs it).

    campaign.py --bin DIR --out DIR --seconds S --seed N [--schedule-only]

The schedule is drawn from the seed alone (Python's Mersenne Twister), printed before the rig
starts and written to OUT/schedule.json, so a run can be repeated: the same seed gives the same
events at the same times. Each kind comes once before any repeats, so a short run has them all:

  kill     SIGKILL of plant-sim or controller-svc (`ftcctl up --restart on-failure` restarts it)
  freeze   SIGSTOP, then SIGCONT after 10-200 ms, of hw-bridge, controller-svc or plant-sim
  switch   `ftcctl switch LAW`, bumpless or --hard
  fault    `ftcctl fault inject` on a joint, and its `fault clear` 1-4 s later
  reload   `ftcctl reload` of a good config, or of a broken one (refused; the good one is put back)
  stress   stress-ng on both cores for 2-6 s
  gateway  SIGKILL of the rig's gateway, restarted 0.2-2 s later
  cut      the gateway's link down for 0.1-2 s (a veth into a network namespace; root only)

Then two short phases on rigs of their own (tests/chaos/phases.py): a real-time rig whose
hw-bridge, the run's clock, is SIGKILLed (`up` does not restart it: the plant's drive watchdog
brakes, `up` exits 1 and writes the partial run), and a lockstep rig under freezes, switches,
faults and reloads drawn from the seed (OUT/lockstep-schedule.json), ended by a SIGKILL of
controller-svc (in lockstep a dead child ends the run).

At the end the invariants are checked and printed as a table (see `check`); the exit code is 0
only when every row holds.
"""

import argparse
import json
import os
import random
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import invariants
import phases

# The lockstep phase's wall time: a lockstep rig records about 20 000 cycles a second.
LOCKSTEP_S, LOCKSTEP_SHORT_S = 20, 8

KINDS = ["kill", "freeze", "switch", "fault", "reload", "stress", "gateway", "cut"]
WEIGHTS = {"kill": 2, "freeze": 4, "switch": 4, "fault": 2, "reload": 2, "stress": 1, "gateway": 1, "cut": 1}
LAWS = ["baseline", "s-tsmc1", "s-tsmc2"]
SERVICES = ["hw-bridge", "controller-svc", "plant-sim"]


def draw(rng, kind):
    """One event of `kind`, its parameters drawn from `rng`."""
    if kind == "kill":
        return {"target": rng.choice(["plant-sim", "controller-svc"])}
    if kind == "freeze":
        target = rng.choice(SERVICES)
        # A plant frozen below 100 ms (plant_lost_cycles) is a stall, above it a lost plant.
        ms = rng.choice([rng.uniform(20, 60), rng.uniform(150, 200)]) if target == "plant-sim" else rng.uniform(10, 200)
        return {"target": target, "ms": round(ms, 1)}
    if kind == "switch":
        return {"law": rng.choice(LAWS), "hard": rng.random() < 0.5}
    if kind == "fault":
        return {"joint": rng.randint(1, 3), "f_nm": round(rng.uniform(-40, -10), 1), "clear_after_s": round(rng.uniform(1, 4), 2)}
    if kind == "reload":
        return {"good": rng.random() < 0.5}
    if kind == "stress":
        return {"seconds": round(rng.uniform(2, 6), 1)}
    if kind == "gateway":
        return {"down_s": round(rng.uniform(0.2, 2), 2)}
    return {"ms": round(rng.uniform(100, 2000), 0)}


def schedule(seed, seconds):
    """The campaign's events: (time from the rig's first cycle, kind, parameters), in time order."""
    kinds = [k for k, w in WEIGHTS.items() for _ in range(w)]
    return phases.timeline(random.Random(seed), KINDS, kinds, (5.0, seconds - 8), (1.5, 4.5), draw)


class Rig:
    """The rig under test: `ftcctl up` in real time, its gateway and the link's far end."""

    def __init__(self, bindir, out, seconds, seed, phase="", link=True):
        self.bin, self.out, self.seconds = Path(bindir), Path(out), seconds
        self.name = f"chaos-{seed}" + (f"-{phase}" if phase else "")
        self.run = self.out / (phase or "run")
        self.net = invariants.Link.make(seed) if link and os.geteuid() == 0 else None
        self.gateway = None
        self.stress = []
        self.rss = {}

    def ftcctl(self, *args, timeout=10, whole=False):
        p = subprocess.run([str(self.bin / "ftcctl"), *args, "--rig", self.name], capture_output=True, text=True, timeout=timeout)
        return p.returncode, p.stdout if whole else (p.stdout + p.stderr).strip()[-300:]

    def status(self):
        code, text = self.ftcctl("status", "--json", "--timeout-ms", "500", whole=True)
        try:
            return json.loads(text) if code == 0 else None
        except json.JSONDecodeError:
            return None

    def cycle(self):
        s = self.status()
        return s["cycle"] if s else None

    def pid(self, name):
        p = subprocess.run(["pgrep", "-f", f"{self.bin}/{name} --config {self.run}/config.toml"], capture_output=True, text=True)
        pids = [int(x) for x in p.stdout.split()]
        return pids[0] if pids else None

    def start(self, config):
        args = [str(self.bin / "ftcctl"), "up", "--config", str(config), "--mode", "realtime", "--rig", self.name,
                "--duration", str(self.seconds + 5), "--restart", "on-failure", "--max-restarts", "100000",
                "--quiet", "--out", str(self.run)]
        self.up = subprocess.Popen(args, stdout=open(self.out / "up.log", "w"), stderr=subprocess.STDOUT)
        deadline = time.time() + 60
        while self.cycle() is None:
            if time.time() > deadline or self.up.poll() is not None:
                sys.exit(f"the rig did not start: {(self.out / 'up.log').read_text()[-2000:]}")
            time.sleep(0.2)
        self.start_gateway()
        if self.net:
            self.net.listen(self.out, self.name)

    def start_gateway(self):
        endpoint = self.net.endpoint if self.net else "tcp/127.0.0.1:17447"
        log = open(self.out / "gateway.log", "a")
        self.gateway = subprocess.Popen([str(self.bin / "ftcctl"), "gateway", "--rig", self.name, "--listen", endpoint],
                                        stdout=log, stderr=subprocess.STDOUT)

    def sample_rss(self, t):
        for name in SERVICES:
            pid = self.pid(name)
            try:
                kb = int(next(l.split()[1] for l in open(f"/proc/{pid}/status") if l.startswith("VmRSS")))
            except (OSError, StopIteration, TypeError):
                continue
            self.rss.setdefault(f"{name}/{pid}", []).append((round(t, 1), kb))


def act(rig, e):
    """Carries out event `e`; returns what happened (exit code, answer)."""
    k = e["kind"]
    if k == "kill":
        pid = rig.pid(e["target"])
        if pid is None:
            return {"done": False, "why": "not running"}
        os.kill(pid, signal.SIGKILL)
        return {"done": True, "pid": pid}
    if k == "freeze":
        pid = rig.pid(e["target"])
        if pid is None:
            return {"done": False, "why": "not running"}
        os.kill(pid, signal.SIGSTOP)
        time.sleep(e["ms"] / 1000)
        os.kill(pid, signal.SIGCONT)
        return {"done": True, "pid": pid}
    if k == "switch":
        code, text = rig.ftcctl("switch", e["law"], *(["--hard"] if e["hard"] else []))
        return {"done": code == 0, "exit": code, "answer": text}
    if k == "fault":
        code, text = rig.ftcctl("fault", "inject", "--joint", str(e["joint"]), "--f-nm", str(e["f_nm"]))
        return {"done": code == 0, "exit": code, "answer": text}
    if k == "clear":
        code, text = rig.ftcctl("fault", "clear", "--joint", str(e["joint"]))
        return {"done": code == 0, "exit": code, "answer": text}
    if k == "reload":
        return reload(rig, e["good"])
    if k == "stress":
        rig.stress.append(subprocess.Popen(["stress-ng", "--cpu", "2", "--timeout", f"{e['seconds']}s", "--quiet"]))
        return {"done": True}
    if k == "gateway":
        if rig.gateway.poll() is not None:
            return {"done": False, "why": "the gateway is down already"}
        rig.gateway.kill()
        rig.gateway.wait()
        threading.Timer(e["down_s"], rig.start_gateway).start()
        return {"done": True}
    if k == "cut":
        if not rig.net:
            return {"done": False, "why": "no network namespace (not root)"}
        rig.net.cut(e["ms"] / 1000)
        return {"done": True}
    raise ValueError(k)


def reload(rig, good):
    """A good reload, or a broken config refused (exit 1) with the good one put back at once."""
    path = rig.run / "config.toml"
    text = path.read_text()
    if not good:
        path.write_text(text + "\n[[[ not toml\n")
    try:
        code, answer = rig.ftcctl("reload")
    finally:
        path.write_text(text)
    return {"done": code == (0 if good else 1), "exit": code, "answer": answer}


def campaign(rig, events):
    """Runs `events` on their times from the rig's first cycle; returns them with what happened."""
    t0, log, next_rss = time.time(), [], 0.0
    for e in events:
        while time.time() - t0 < e["t"]:
            now = time.time() - t0
            if now >= next_rss:
                rig.sample_rss(now)
                next_rss = now + 10
            time.sleep(min(0.05, max(0.0, e["t"] - now)))
        cycle = rig.cycle()
        got = act(rig, e)
        log.append({**e, "cycle": cycle, **got, "at": round(time.time() - t0, 3)})
        line = json.dumps(log[-1])
        print(line[:200], flush=True)
    while rig.up.poll() is None and time.time() - t0 < rig.seconds + 60:
        now = time.time() - t0
        if now >= next_rss:
            rig.sample_rss(now)
            next_rss = now + 10
        time.sleep(0.2)
    return log


def shm_files():
    """/dev/shm and /tmp/iceoryx2 now (the rig's must be gone when it ends)."""
    files = set(os.listdir("/dev/shm"))
    if os.path.isdir("/tmp/iceoryx2"):
        files |= {f"iceoryx2/{x}" for x in os.listdir("/tmp/iceoryx2")}
    return files


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--bin", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--config", required=True)
    ap.add_argument("--seconds", type=float, required=True)
    ap.add_argument("--seed", type=int, required=True)
    ap.add_argument("--schedule-only", action="store_true")
    ap.add_argument("--check-only", action="store_true", help="check the invariants of a finished campaign in --out again")
    a = ap.parse_args()
    events = schedule(a.seed, a.seconds)
    lock_s = LOCKSTEP_S if a.seconds >= 600 else LOCKSTEP_SHORT_S
    lock_events = phases.lockstep_schedule(a.seed, lock_s, draw)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "schedule.json").write_text(json.dumps(events, indent=1))
    (out / "lockstep-schedule.json").write_text(json.dumps(lock_events, indent=1))
    counts = {k: sum(e["kind"] == k for e in events) for k in KINDS + ["clear"]}
    print(f"schedule (seed {a.seed}, {a.seconds:.0f} s): {len(events)} events: {counts}")
    for e in events:
        print("  " + json.dumps(e))
    print(f"then hw-bridge killed on a real-time rig of its own, and a lockstep rig for {lock_s} s: {len(lock_events)} events")
    for e in lock_events:
        print("  " + json.dumps(e))
    if a.schedule_only:
        return 0
    rig = Rig(a.bin, out, a.seconds, a.seed, link=not a.check_only)
    if a.check_only:
        saved = json.loads((out / "campaign.json").read_text())
        rig.rss = saved["rss"]
        # The files left when the rig ended, as the campaign saw them; a campaign saved before
        # they were kept is judged against the machine's files now.
        after = set(saved["shm_after"]) if "shm_after" in saved else shm_files()
        rows = invariants.check(rig, saved["events"], saved["up_exit"], set(saved["shm_before"]), lambda: after)
        log = saved["events"]
        if "bridge" in saved:
            rows += phases.bridge_rows(out, saved["bridge"])
            lock = Rig(a.bin, out, lock_s, a.seed, "lockstep", link=False)
            rows += phases.lockstep_rows(lock, saved["lockstep"], saved["lockstep_exit"], (out / "lockstep-up.log").read_text())
            log = log + [saved["bridge"]] + saved["lockstep"]
        return invariants.table(rows, log, out)
    before = shm_files()
    try:
        rig.start(a.config)
        log = campaign(rig, events)
    finally:
        if rig.gateway and rig.gateway.poll() is None:
            # The campaign's own end: a clean stop, so the gateway's iceoryx2 node goes with it.
            rig.gateway.terminate()
            rig.gateway.wait(timeout=10)
        for s in rig.stress:
            s.wait()
        if rig.net:
            rig.net.close()
    code = rig.up.wait(timeout=120)
    (out / "events.json").write_text(json.dumps(log, indent=1))
    print("the bridge phase: a real-time rig whose hw-bridge is killed", flush=True)
    killed = phases.bridge(Rig(a.bin, out, 30, a.seed, "bridge", link=False), a.config)
    print(json.dumps(killed), flush=True)
    print(f"the lockstep phase: {lock_s} s", flush=True)
    lock = Rig(a.bin, out, lock_s, a.seed, "lockstep", link=False)
    lock_log, lock_code = phases.lockstep(lock, a.config, lock_events, act)
    rows = invariants.check(rig, log, code, before, shm_files)
    rows += phases.bridge_rows(out, killed)
    rows += phases.lockstep_rows(lock, lock_log, lock_code, (out / "lockstep-up.log").read_text())
    saved = {"events": log, "rss": rig.rss, "up_exit": code, "shm_before": sorted(before),
             "shm_after": sorted(shm_files()), "bridge": killed, "lockstep": lock_log, "lockstep_exit": lock_code}
    (out / "campaign.json").write_text(json.dumps(saved))
    return invariants.table(rows, log + [killed] + lock_log, out)

if __name__ == "__main__":
    sys.exit(main())
