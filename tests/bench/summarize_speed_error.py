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
      "| exposed: asymptotic / at final error | learning s | learning share | adaptive/classic s per sample |")
print("|---|---|---|---|---|---|---|---|---|")
for path in sys.argv[1:]:
    rows = list(csv.DictReader(open(path)))
    pts = {"classic": [], "adaptive": []}
    exposed = {"classic": [], "adaptive": []}
    for r in rows:
        learn = float(r["learn_seconds"])
        pts[r["sampler"]].append((float(r["seconds"]) - learn, float(r["relMSE"]), int(r["spp"]), learn))
        if r.get("relMSE_exposed"):
            exposed[r["sampler"]].append((float(r["seconds"]) - learn, float(r["relMSE_exposed"]), int(r["spp"]), learn))
    learn = pts["adaptive"][0][3]

    def speedups(pts):
        cc = statistics.median(t * e for t, e, _, _ in pts["classic"])
        ca = statistics.median(t * e for t, e, _, _ in pts["adaptive"])
        e_c = max(pts["classic"])[1]
        return cc, ca, cc / ca, (cc / e_c) / (learn + ca / e_c)

    cc, ca, asymptotic, speed_at = speedups(pts)
    exposed_text = "%.2fx / %.2fx" % speedups(exposed)[2:] if exposed["classic"] and exposed["adaptive"] else "-"
    per_sample = statistics.median(a[0] / c[0] for a, c in zip(sorted(pts["adaptive"], key=lambda p: p[2]),
                                                                sorted(pts["classic"], key=lambda p: p[2])))
    share = learn / (learn + max(pts["adaptive"])[0])
    name = os.path.basename(path).rsplit(".", 1)[0]
    print("| %s | %.4g | %.4g | %.2fx | %.2fx | %s | %.2f | %.0f%% | %.2f |" % (name, cc, ca, asymptotic, speed_at, exposed_text, learn,
                                                                         100 * share, per_sample))
