#!/usr/bin/python3
"""PyTorch CPU reference for fs_bench's DINOv2 rows: the HF-equivalent forward of
scripts/make_fixtures.py on random ViT-S/B/L weights at 518^2, in fp32 and under
torch.autocast("cpu", dtype=torch.bfloat16). Prints one JSON line per (model, precision)."""
import json
import os
import sys
import time

import torch

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "scripts"))
from make_fixtures import dinov2_forward, dinov2_weights  # noqa: E402

torch.set_num_threads(int(sys.argv[1]) if len(sys.argv) > 1 else os.cpu_count())
quick = "--quick" in sys.argv
models = (("ViT-B/14", 768, 12),) if quick else (("ViT-S/14", 384, 12), ("ViT-B/14", 768, 12), ("ViT-L/14", 1024, 24))
for name, D, depth in models:
    t = dinov2_weights(D=D, depth=depth, mlp=4 * D, grid=37, registers=4, seed=0)
    x = torch.randn(1, 3, 518, 518)
    for prec in ("fp32", "bf16"):
        with torch.no_grad(), torch.autocast("cpu", dtype=torch.bfloat16, enabled=prec == "bf16"):
            dinov2_forward(t, x)  # warm-up
            s = float("inf")
            for _ in range(2):  # best of two
                t0 = time.perf_counter()
                dinov2_forward(t, x)
                s = min(s, time.perf_counter() - t0)
        print(json.dumps({"model": name, "precision": prec, "size": 518, "torch_ms": 1e3 * s}), flush=True)
