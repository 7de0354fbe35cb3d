#!/usr/bin/env bash
# Installs every Debian package Frontier-Seg needs to build and test. Idempotent, non-interactive.
# Usage: sudo bash scripts/setup.sh [--dev]   (--dev adds the PyTorch/sklearn references used by scripts/ and bench/,
#   and the aarch64 cross compiler of scripts/check_aarch64.sh)
set -euo pipefail
pkgs=(build-essential cmake pkg-config
      libopencv-dev libopencv-contrib-dev libpng-dev libjpeg-dev libdeflate-dev   # PNG / JPEG read and written directly (src/io/image_codec.hpp, png_direct.hpp)
      libopenblas-dev libopenblas-openmp-dev
      libdnnl-dev ocl-icd-opencl-dev   # oneDNN; its CMake config looks for OpenCL (only Recommended, so named here)
      libfaiss-dev libeigen3-dev
      nlohmann-json3-dev libcli11-dev
      libgtest-dev libgmock-dev libbenchmark-dev
      clang libclang-rt-14-dev libomp-dev   # the libFuzzer build: clang, its fuzzer runtime, its OpenMP
      libzstd-dev liblz4-dev libbz2-dev zlib1g-dev libsqlite3-dev   # bags: MCAP/ROS 1 chunks, rosbag2 sqlite3
      libavformat-dev libavcodec-dev libswscale-dev libavutil-dev ffmpeg   # video files (frame-exact seek); ffmpeg writes the test videos
      libopenmpi-dev openmpi-bin   # mpirun -np N frontier-seg segment ... (sharded windows)
      python3-rosbag python3-rospy python3-sensor-msgs python3-std-msgs python3-roslz4 python3-numpy python3-pil   # ROS 1 bag fixtures (Debian's rosbag)
      procps   # pgrep/pkill in the MPI test (not in a minimal Debian)
      qemu-user   # the tests on emulated AVX2-only and SSE4.2-only CPUs (scripts/check_isas.sh)
      python3 chromium)   # the CLI tests' JSON checks; the headless render of report.html
if [[ "${1:-}" == "--dev" ]]; then
  pkgs+=(python3-numpy python3-torch python3-torchvision python3-sklearn g++-aarch64-linux-gnu)
fi
missing=()
for p in "${pkgs[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if ((${#missing[@]})); then
  SUDO=""; [[ $(id -u) -ne 0 ]] && SUDO="sudo"
  export DEBIAN_FRONTEND=noninteractive
  $SUDO apt-get update -qq
  $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi
# MCAP fixture writer/reader (@mcap/core and friends, versions pinned by package-lock.json).
# Debian 12's nodejs is 18; any Node >= 18 does, so an installed one is kept.
if ! command -v node >/dev/null || ! command -v npm >/dev/null; then
  SUDO=""; [[ $(id -u) -ne 0 ]] && SUDO="sudo"
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends nodejs npm
fi
fixtures="$(cd "$(dirname "$0")/.." && pwd)/tests/fixtures/bags"
if [[ ! -d "$fixtures/node_modules/@mcap/core" || "$fixtures/package-lock.json" -nt "$fixtures/node_modules" ]]; then
  (cd "$fixtures" && npm ci --no-audit --no-fund --loglevel=error >/dev/null)
fi
