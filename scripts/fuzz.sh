#!/usr/bin/env bash
# Builds the libFuzzer targets with clang (ASan + UBSan) and runs each for FUZZ_SECONDS (default
# 6: a smoke run inside CI's 20 minutes — clean-clone runs took 1094-1319 s with 10; fuzz longer
# by hand, e.g. FUZZ_SECONDS=600) from a scratch copy of its seed corpus in fuzz/corpus/. Any crash, leak or sanitizer report
# fails the script; the reproducer is kept in build-fuzz/crashes/.
set -euo pipefail
cd "$(dirname "$0")/.."
secs=${FUZZ_SECONDS:-6}
CC=clang CXX=clang++ cmake -S . -B build-fuzz -DCMAKE_BUILD_TYPE=RelWithDebInfo -DFRONTIER_SEG_FUZZ=ON \
  -DFRONTIER_SEG_BUILD_TESTS=OFF -DFRONTIER_SEG_BUILD_BENCH=OFF >/dev/null
cmake --build build-fuzz -j"$(nproc)" --target fuzz_safetensors fuzz_colormap fuzz_list_file fuzz_run_json fuzz_npy fuzz_window fuzz_indexed_png fuzz_png_frame \
  fuzz_mcap fuzz_ros1 fuzz_cdr fuzz_db3_message
mkdir -p build-fuzz/crashes
status=0
for t in safetensors colormap list_file run_json npy window indexed_png png_frame mcap ros1 cdr db3_message; do
  work=$(mktemp -d)
  cp fuzz/corpus/$t/* "$work/"
  if build-fuzz/fuzz/fuzz_$t "$work" -max_total_time="$secs" -rss_limit_mb=2048 -max_len=65536 \
       -artifact_prefix=build-fuzz/crashes/$t- -print_final_stats=1 > build-fuzz/fuzz_$t.log 2>&1; then
    echo "fuzz_$t: clean ($(grep -o 'stat::number_of_executed_units: *[0-9]*' build-fuzz/fuzz_$t.log | grep -o '[0-9]*$') runs in ${secs}s)"
  else
    echo "fuzz_$t: FAILED"; tail -40 build-fuzz/fuzz_$t.log; status=1
  fi
  rm -rf "$work"
done
exit $status
