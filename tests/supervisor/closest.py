#!/usr/bin/env python3
"""One row: a run's automatic switches and how close φ̂ came to the band (largest φ̂ / threshold on
its side, 1 = on it; safe-stop cycles left out). usage: closest.py THRESHOLDS RUN_DIR LABEL RATE"""
import csv
import json
import re
import sys

th, run, label, rate = sys.argv[1:5]
text = open(th).read()
lo = [float(x) for x in re.search(r"fault_lower = \[(.*)\]", text).group(1).split(",")]
hi = [float(x) for x in re.search(r"fault_upper = \[(.*)\]", text).group(1).split(",")]
rep = json.load(open(f"{run}/report.json"))
best = (0.0, 0, 0)
for r in csv.DictReader(open(f"{run}/trace.csv")):
    if "safe_stop" in r["flags"]:
        continue
    for j in range(1, len(lo) + 1):
        v = float(r[f"phi_hat_{j}"])
        share = v / (hi[j - 1] if v > 0 else lo[j - 1])
        if share > best[0]:
            best = (share, j, int(r["cycle"]))
print(f"| {label} | {rate} Hz | {len(rep['supervisor']['switches'])} | "
      f"{best[0] * 100:.0f} % of the band (joint {best[1]}, cycle {best[2]}) |")
