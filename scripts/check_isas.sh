#!/usr/bin/env bash
# The kernel and pipeline tests on x86-64 CPUs older than the build machine, emulated by QEMU's user
# mode (Debian's qemu-user, which scripts/setup.sh installs): Haswell (AVX2 + FMA, no AVX-512: most
# robot computers' Intel and AMD parts) and Nehalem (SSE4.2, no AVX: the target_clones defaults and
# oneDNN's SSE4.1 kernels), then the segment command on a demo clip. A CI host with AVX-512 otherwise
# never runs those dispatch paths; on it, --precision bf16 failed at its first frame on AVX2 CPUs.
# Usage: bash scripts/check_isas.sh [BUILD_DIR]   (default build; its tests/frontier_seg_tests)
set -euo pipefail
cd "$(dirname "$0")/.."
bin="${1:-build}/tests/frontier_seg_tests"
[[ -x "$bin" ]] || { echo "check_isas: $bin not built" >&2; exit 1; }
command -v qemu-x86_64 >/dev/null || { echo "check_isas: qemu-x86_64 not found (bash scripts/setup.sh installs qemu-user)" >&2; exit 1; }
# What dispatches on the CPU's features, end to end through the segmenter and the online bank; the
# I/O suites are ISA-independent and slow under emulation. ~65 s in all on 2 cores.
filter='Pooling*:Descriptors*:KMeans*:GlobalKMeans*:MinCostAssignment*:KMeansSeeding*:Segmenter*:DinoV2*:MobileNetV2*:Precision*'
filter+=':Bicubic*:VecMath*:Attention*:ImageTensor*:Online*:OnlineBank*:FastSlico*:Lab8*:Grids/*'
# Left out: the slowest ones that test no ISA-dependent code beyond what the others run (the
# online state's bound and emission order, OpenCV's SLICO, the bounded Lloyd's 3 long runs).
filter+=':-KMeans.BoundedLloydGivesTheFullAssignmentsResult:FastSlico.BoundaryQualityNoWorseThanOpenCVOnCamVid'
filter+=':Online.StateIsBoundedAndDoesNotGrowWithTheStream:Online.EachFrameEmittedOnceInOrderAfterItsCommitDelay'
log_dir=$(mktemp -d)
trap 'rm -rf "$log_dir"' EXIT
# OpenBLAS's own detection picks its Haswell kernels under emulated Nehalem (it crashed in
# sgemm_beta_HASWELL), so it is told the emulated core; oneDNN and our dispatch read CPUID.
declare -A blas=([Haswell]=HASWELL [Nehalem]=NEHALEM)
# The feature each CPU lacks, as the tests report it: proof that the emulation hid it.
declare -A lacks=([Haswell]="this CPU lacks avx512f" [Nehalem]="this CPU lacks avx2")
cpus=(Haswell Nehalem)
pids=()
for cpu in "${cpus[@]}"; do
  qemu-x86_64 -cpu "$cpu" -E OPENBLAS_CORETYPE="${blas[$cpu]}" -E OMP_NUM_THREADS=1 "$bin" --gtest_filter="$filter" \
    > "$log_dir/$cpu.txt" 2>&1 &
  pids+=($!)
done
rc=0
for i in "${!cpus[@]}"; do
  cpu=${cpus[$i]}
  if ! wait "${pids[$i]}"; then
    echo "check_isas: tests failed on emulated $cpu:" >&2
    grep -v "TCG doesn't support" "$log_dir/$cpu.txt" | grep -E 'FAILED|Failure|error|signal' | head -20 >&2 || true
    rc=1
  elif ! grep -q "${lacks[$cpu]}" "$log_dir/$cpu.txt"; then
    echo "check_isas: emulated $cpu did not hide its missing features (no '${lacks[$cpu]}')" >&2
    rc=1
  else
    echo "emulated $cpu: $(grep -E '^\[  PASSED  \]' "$log_dir/$cpu.txt" | sed 's/\[  PASSED  \] //')"
  fi
done
# The command itself on each: a demo clip through MobileNetV2 (the small fixture) with --precision
# bf16, which oneDNN cannot run below AVX-512 (it runs fp32 and says so), and the DINOv2 fixture.
cli="${1:-build}/libexec/frontier-seg"
if [[ $rc == 0 && -x "$cli" ]]; then
  "$cli" demo -o "$log_dir/demo" --frames 4 --quiet > /dev/null
  frames=$(dirname "$(find "$log_dir/demo/demo-input" -name '0000.png' | head -1)")
  for cpu in "${cpus[@]}"; do
    for bb in "mobilenetv2 --weights tests/fixtures/mnv2_w035.safetensors --size 96 --precision bf16" \
              "dinov2 --weights tests/fixtures/dinov2_reg4.safetensors --size 56"; do
      out="$log_dir/$cpu-${bb%% *}"
      # shellcheck disable=SC2086
      if qemu-x86_64 -cpu "$cpu" -E OPENBLAS_CORETYPE="${blas[$cpu]}" "$cli" segment "$frames" -o "$out" -q --backbone $bb \
           --region-size 8 --k-local 8 --k-global 4 --window 2 > "$out.log" 2>&1 && [[ $(ls "$out/labels" | wc -l) == 4 ]]; then
        echo "emulated $cpu: segment --backbone ${bb%% *}: 4 frames labelled"
      else
        echo "check_isas: segment --backbone $bb failed on emulated $cpu:" >&2
        grep -v "TCG doesn't support" "$out.log" | tail -5 >&2
        rc=1
      fi
    done
  done
fi
exit $rc
