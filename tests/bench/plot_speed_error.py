#!/usr/bin/env python3
"""Log-log plot of relMSE against seconds, one curve per configuration, from an envgrid-bench CSV: plot_speed_error.py CSV PNG [TITLE]."""
import csv, sys

import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt

rows = list(csv.DictReader(open(sys.argv[1])))
fig, ax = plt.subplots(figsize=(6, 4.5))
names = []
for r in rows:
    if r["sampler"] not in names:
        names.append(r["sampler"])
for name, style in zip(names, ("o-", "s-", "^-", "d-", "v-", "x-")):
    pts = [(float(r["seconds"]), float(r["relMSE"])) for r in rows if r["sampler"] == name]
    if pts:
        ax.loglog(*zip(*pts), style, label=name + (" (incl. prepass)" if name != "brute+classic" else ""))
ax.set_xlabel("seconds")
ax.set_ylabel("relMSE")
ax.set_title(sys.argv[3] if len(sys.argv) > 3 else "")
ax.grid(True, which="both", alpha=0.3)
ax.legend()
fig.tight_layout()
fig.savefig(sys.argv[2], dpi=100)
