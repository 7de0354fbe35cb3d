#!/usr/bin/python3
"""scikit-learn reference for fs_bench's k-means rows: same data (.npy written by fs_bench), same
K, 3 restarts of k-means++ and Lloyd iterations. Prints one JSON line per case."""
import json
import sys
import time

import numpy as np
from sklearn.cluster import KMeans

bench = json.load(open(sys.argv[1]))
for what, c in bench.get("kmeans", {}).items():
    x = np.load(c["npy"])
    km = KMeans(n_clusters=c["k"], n_init=3, init="k-means++", max_iter=50, tol=1e-4, algorithm="lloyd", random_state=0)
    s = float("inf")
    for _ in range(2):  # best of two, as fs_bench times ours (the machine's speed drifts)
        t0 = time.perf_counter()
        km.fit(x)
        s = min(s, time.perf_counter() - t0)
    print(json.dumps({"what": what, "sklearn_s": s, "sklearn_inertia": float(km.inertia_),
                      "ours_speedup": s / c["ours_s"], "ours_inertia_vs_sklearn_pct": 100 * (c["ours_inertia"] / km.inertia_ - 1)}))
