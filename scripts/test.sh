#!/usr/bin/env bash
# The test command (CI runs exactly this through .ci/run):
#   1. install what the build needs, build, run the suite (unit tests + CLI end-to-end tests);
#   2. install into a temporary prefix and build + run examples/ against the installed package,
#      and render a demo report.html in headless Chromium (scripts/check_report.sh);
#   3. the same suite under AddressSanitizer + UndefinedBehaviorSanitizer;
#   4. every libFuzzer target for FUZZ_SECONDS (default 6) each (the whole command stays under 20 minutes on 2 cores).
# Tests that need ../shared skip with a message when it is absent. FS_QUICK=1 runs step 1 only.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release
cmake --build build -j"$(nproc)"
(cd build && ctest --output-on-failure -j"$(nproc)")
total=$(cd build && ctest -N | sed -n 's/^Total Tests: //p')
[[ "${FS_QUICK:-0}" == 1 ]] && exit 0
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
