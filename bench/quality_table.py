"""Prints bench/quality.sh's table from its results.jsonl: one row per (variant, dataset), then each
variant's mean over the datasets. mIoU is the temporal (one mapping per sequence) score."""
import collections, json, statistics, sys

rows = [json.loads(l) for l in open(sys.argv[1]) if l.strip()]
by = collections.OrderedDict()
for r in rows:
    by.setdefault((r["variant"], r["dataset"]), []).append(r)

def sd(x):
    return statistics.pstdev(x) if len(x) > 1 else 0.0

print("| variant | dataset | temporal mIoU (mean ± std) | zero-shot mIoU | OSE | USE | label-change rate | labels used | frames/s | latency (frames) | peak RSS MiB |")
print("|---|---|--:|--:|--:|--:|--:|--:|--:|--:|--:|")
summary = collections.OrderedDict()
for (v, d), rs in by.items():
    mi = [r["miou"] for r in rs]
    fps = sum(r["frames"] for r in rs) / sum(r["seconds"] for r in rs)
    mean = lambda k: statistics.mean(r[k] for r in rs)
    used = [r["ids"] for r in rs if "ids" in r]  # results from before the count was recorded lack it
    ids = (f"{min(used)}" if min(used) == max(used) else f"{min(used)}–{max(used)}") if used else "–"
    print(f"| {v} | {d} | {statistics.mean(mi):.1f} ± {sd(mi):.1f} | {mean('zs_miou'):.1f} | {mean('ose'):.3f} | "
          f"{mean('use'):.3f} | {mean('flicker'):.3f} | {ids} | {fps:.1f} | {max(r.get('latency', 0) for r in rs)} | "
          f"{max(r.get('rss_mib', 0) for r in rs):.0f} |")
    if d.endswith("-all"):  # the long streams are summarised apart from the visible sets
        continue
    s = summary.setdefault(v, {"miou": [], "zs": [], "sd": [], "flicker": [], "frames": 0, "seconds": 0.0})
    s["miou"].append(statistics.mean(mi)); s["zs"].append(mean("zs_miou")); s["sd"].append(sd(mi))
    s["flicker"].append(mean("flicker")); s["frames"] += sum(r["frames"] for r in rs); s["seconds"] += sum(r["seconds"] for r in rs)
print()
print("Means over the visible sets (the long *-all streams excluded):")
print()
print("| variant | mean temporal mIoU | mean zero-shot mIoU | largest seed std | mean label-change rate | frames/s |")
print("|---|--:|--:|--:|--:|--:|")
for v, s in summary.items():
    print(f"| {v} | {statistics.mean(s['miou']):.2f} | {statistics.mean(s['zs']):.2f} | {max(s['sd']):.2f} | "
          f"{statistics.mean(s['flicker']):.3f} | {s['frames'] / s['seconds']:.1f} |")
