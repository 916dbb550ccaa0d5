#!/usr/bin/env python3
"""The supervisor's acceptance table from run folders (issue: "The rig chooses its law").

usage: table.py ONSET_S RUN_DIR...   (each RUN_DIR holds trace.csv and report.json)

Per run: the switch delay (t of the first automatic switch to the fault law minus the onset, in
cycles and ms), pre-fault median |Δτ| (median over t in [1 s, onset − 0.1 s] of max_j |τ_j(k) −
τ_j(k−1)|, commanded), pre-fault median |e| (median of max_j |e_j| over the same cycles), the
post-fault peak per joint (max |e_j| from the onset on), the largest max_j |e_j| from 0.3 s after
the onset on, and the number of automatic switches (to the fault law, and in all).
"""
import csv
import json
import os
import statistics
import sys


def figures(run, onset):
    rows = list(csv.DictReader(open(os.path.join(run, "trace.csv"))))
    rep = json.load(open(os.path.join(run, "report.json")))
    n = sum(1 for k in rows[0] if k.startswith("e_"))
    t = [float(r["t"]) for r in rows]
    e = [[abs(float(r[f"e_{j}"])) for j in range(1, n + 1)] for r in rows]
    tau = [[float(r[f"tau_{j}"]) for j in range(1, n + 1)] for r in rows]
    pre = [k for k in range(1, len(rows)) if 1.0 <= t[k] < onset - 0.1]
    dtau = statistics.median(max(abs(a - b) for a, b in zip(tau[k], tau[k - 1])) for k in pre)
    e_pre = statistics.median(max(e[k]) for k in pre)
    post = [k for k in range(len(rows)) if t[k] >= onset]
    peak = [max(e[k][j] for k in post) for j in range(n)]
    late = max(max(e[k]) for k in range(len(rows)) if t[k] >= onset + 0.3)
    sw = rep.get("supervisor", {}).get("switches", [])
    on_fault = [s for s in sw if s["reason"] == "fault"]
    period = t[1] - t[0]
    delay = (on_fault[0]["t"] - onset) if on_fault else None
    return {
        "run": rep["controller"] + ("" if os.path.basename(run) in rep["controller"] else f" ({os.path.basename(run)})"),
        "delay": "—" if delay is None else f"{round(delay / period)} ({delay * 1e3:.0f} ms)",
        "dtau": dtau,
        "e_pre": e_pre,
        "peak": peak,
        "late": late,
        "switches": f"{len(on_fault)} / {len(sw)}",
    }


def main():
    onset = float(sys.argv[1])
    print("| run | switch delay, cycles | pre-fault median \\|Δτ\\| (N·m) | pre-fault median \\|e\\| (µrad) "
          "| post-fault peak per joint (mrad) | max \\|e\\| from onset + 0.3 s (mrad) | auto switches (to fault law / all) |")
    print("|---|---|---|---|---|---|---|")
    for run in sys.argv[2:]:
        f = figures(run, onset)
        peak = " / ".join(f"{p * 1e3:.3f}" for p in f["peak"])
        print(f"| {f['run']} | {f['delay']} | {f['dtau']:.2f} | {f['e_pre'] * 1e6:.2f} | {peak} "
              f"| {f['late'] * 1e3:.3f} | {f['switches']} |")


if __name__ == "__main__":
    main()
