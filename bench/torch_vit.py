#!/usr/bin/python3
"""PyTorch CPU reference for fs_bench's DINOv2 rows: the HF-equivalent forward of
scripts/make_fixtures.py on random ViT-S/B weights at 518^2. Prints one JSON line per model."""
import json
import os
import sys
import time

import torch

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "scripts"))
from make_fixtures import dinov2_forward, dinov2_weights  # noqa: E402

torch.set_num_threads(int(sys.argv[1]) if len(sys.argv) > 1 else os.cpu_count())
for name, D in (("ViT-S/14", 384), ("ViT-B/14", 768)):
    t = dinov2_weights(D=D, depth=12, mlp=4 * D, grid=37, registers=4, seed=0)
    x = torch.randn(1, 3, 518, 518)
    with torch.no_grad():
        dinov2_forward(t, x)  # warm-up
        s = float("inf")
        for _ in range(2):  # best of two, as fs_bench times ours
            t0 = time.perf_counter()
            dinov2_forward(t, x)
            s = min(s, time.perf_counter() - t0)
    print(json.dumps({"model": name, "size": 518, "torch_ms": 1e3 * s}))
