#!/usr/bin/env bash
# The bench entry point: builds, runs fs_bench (C++ rows measured in this run), then the
# scikit-learn and PyTorch references on the same inputs when python3-sklearn / python3-torch are
# installed (`bash scripts/setup.sh --dev`), and prints the ratios.  Usage: bench/run.sh [--quick]
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build build -j"$(nproc)" --target fs_bench frontier-seg >/dev/null
threads=$(nproc)
# As the frontier-seg launcher does (tools/launcher.c): passive OpenMP waiting.
export OMP_WAIT_POLICY=${OMP_WAIT_POLICY:-PASSIVE}
out=build/bench.json
./build/bench/fs_bench --threads "$threads" --json "$out" --frontier-seg "$PWD/build/frontier-seg" "$@"
echo
if /usr/bin/python3 -c "import sklearn" 2>/dev/null; then
  /usr/bin/python3 bench/sklearn_kmeans.py "$out" | while read -r line; do
    /usr/bin/python3 -c "import json,sys; r=json.loads(sys.argv[1]); print('| %-52s | sklearn %.2f s | ours %.1fx faster, inertia %+.2f%% vs sklearn |' % (r['what'], r['sklearn_s'], r['ours_speedup'], r['ours_inertia_vs_sklearn_pct']))" "$line"
  done
else echo "(python3-sklearn not installed: scikit-learn rows skipped)"; fi
if /usr/bin/python3 -c "import torch" 2>/dev/null; then
  /usr/bin/python3 bench/torch_vit.py "$threads" "$@" | while read -r line; do
    /usr/bin/python3 -c "
import json,sys; r=json.loads(sys.argv[1]); b=json.load(open(sys.argv[2]))
ours=b['dinov2'].get(r['model'], {}).get(r['precision'])
what='DINOv2 %s 518^2, PyTorch 1.13 CPU %s' % (r['model'], 'fp32' if r['precision'] == 'fp32' else 'autocast bf16')
print('| %-52s | %-26s | %-34s |' % (what, '%.0f ms/frame' % r['torch_ms'], 'ours %.2fx faster' % (r['torch_ms'] / ours['ms']) if ours else ''))" "$line" "$out"
  done
else echo "(PyTorch rows skipped: python3-torch not installed)"; fi
