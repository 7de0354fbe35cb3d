#!/usr/bin/env bash
# The test command (CI runs exactly this through .ci/run):
#   1. install what the build needs, build, run the suite (unit tests + CLI end-to-end tests);
#   2. the kernel and pipeline tests and `segment` on emulated older x86-64 CPUs (AVX2-only, SSE4.2-only: scripts/check_isas.sh);
#   3. install into a temporary prefix and build + run examples/ against the installed package,
#      and render a demo report.html in headless Chromium (scripts/check_report.sh);
#   4. the same suite under AddressSanitizer + UndefinedBehaviorSanitizer;
#   5. every libFuzzer target for FUZZ_SECONDS (default 6) each (the whole command stays under 20 minutes on 2 cores).
# Tests that need ../shared skip with a message when it is absent. FS_QUICK=1 runs step 1 only.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release
cmake --build build -j"$(nproc)"
(cd build && ctest --output-on-failure -j"$(nproc)")
total=$(cd build && ctest -N | sed -n 's/^Total Tests: //p')
[[ "${FS_QUICK:-0}" == 1 ]] && exit 0
echo "== other CPUs: AVX2-only and SSE4.2-only x86-64, emulated"
bash scripts/check_isas.sh
echo "== install + examples"
bash scripts/check_install.sh
echo "== report.html renders in headless Chromium"
rm -rf build/report-check
./build/frontier-seg demo -o build/report-check --frames 12 --quiet >/dev/null
bash scripts/check_report.sh build/report-check/report.html
echo "== sanitizers"
bash scripts/sanitize.sh
echo "== fuzzing"
bash scripts/fuzz.sh
echo "== all steps passed"
echo "summary: $total passed, 0 failed"
