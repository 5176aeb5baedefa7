#!/usr/bin/env python3
"""Speed-against-error table from envgrid-bench CSVs: summarize_speed_error.py CSV [CSV ...]

For each sampler the error constant C = median over the measured points of relMSE x render seconds
(unbiased Monte Carlo: relMSE ~ C / t; the median keeps one firefly-hit point from deciding). Then:
  asymptotic speedup = C_classic / C_adaptive (learning amortised over a long render);
  speedup at E = t_classic(E) / (t_learn + t_adaptive(E)), at E = the error classic reached with its
  largest budget (learning included: this is what the user waits for).
"""
import csv, os, statistics, sys

print("| case | classic C | adaptive C | asymptotic speedup | speedup at classic's final error (incl. learning) "
      "| learning s | learning share | adaptive/classic s per sample |")
print("|---|---|---|---|---|---|---|---|")
for path in sys.argv[1:]:
    rows = list(csv.DictReader(open(path)))
    pts = {"classic": [], "adaptive": []}
    for r in rows:
        learn = float(r["learn_seconds"])
        pts[r["sampler"]].append((float(r["seconds"]) - learn, float(r["relMSE"]), int(r["spp"]), learn))
    cc = statistics.median(t * e for t, e, _, _ in pts["classic"])
    ca = statistics.median(t * e for t, e, _, _ in pts["adaptive"])
    learn = pts["adaptive"][0][3]
    t_c, e_c = max(pts["classic"])[:2]
    speed_at = (cc / e_c) / (learn + ca / e_c)
    per_sample = statistics.median(a[0] / c[0] for a, c in zip(sorted(pts["adaptive"], key=lambda p: p[2]),
                                                                sorted(pts["classic"], key=lambda p: p[2])))
    share = learn / (learn + max(pts["adaptive"])[0])
    name = os.path.basename(path).rsplit(".", 1)[0]
    print("| %s | %.4g | %.4g | %.2fx | %.2fx | %.2f | %.0f%% | %.2f |" % (name, cc, ca, cc / ca, speed_at, learn, 100 * share, per_sample))
