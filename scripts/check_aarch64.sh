#!/usr/bin/env bash
# Compiles every library and CLI source for aarch64 (a robot's Jetson or Raspberry Pi) with
# Debian's cross compiler, to object files: the x86-only code (AVX-512 / AVX2 intrinsics, the
# target_clones dispatch of src/common/simd_clones.hpp) must stay behind its __x86_64__ guards.
# It does not link or run (that needs the arm64 builds of OpenCV, oneDNN and the rest); the
# third-party headers are this machine's, which declare the same API on both architectures.
#   bash scripts/check_aarch64.sh     (the cross compiler comes with `bash scripts/setup.sh --dev`)
set -euo pipefail
cd "$(dirname "$0")/.."
command -v aarch64-linux-gnu-g++ > /dev/null || bash scripts/setup.sh --dev
inc=$(mktemp -d)
obj=$(mktemp -d)
trap 'rm -rf "$inc" "$obj"' EXIT
# Only the third-party headers, not all of /usr/include (whose glibc headers are x86's).
for h in oneapi nlohmann CLI opencv4 png.h pngconf.h pnglibconf.h zlib.h zstd.h zstd_errors.h lz4.h lz4frame.h lz4hc.h \
  sqlite3.h jpeglib.h jerror.h jmorecfg.h bzlib.h libdeflate.h; do
  [[ -e /usr/include/$h ]] && ln -s "/usr/include/$h" "$inc/"
done
arch=/usr/include/x86_64-linux-gnu
for h in zconf.h jconfig.h cblas.h openblas_config.h libavcodec libavformat libavutil libswscale libswresample; do
  [[ -e $arch/$h ]] && ln -s "$arch/$h" "$inc/"
done
mkdir -p "$inc/cvcfg/opencv2"
ln -s "$arch/opencv4/opencv2/cvconfig.h" "$inc/cvcfg/opencv2/"
failed=0
n=0
for f in $(find src tools -name '*.cpp' | sort); do
  n=$((n + 1))
  if ! aarch64-linux-gnu-g++ -std=c++17 -O2 -fopenmp -DFS_VERSION='"check"' -Iinclude -Isrc -Itools \
       -isystem "$inc" -isystem "$inc/opencv4" -isystem "$inc/cvcfg" -c "$f" -o "$obj/$(echo "$f" | tr / _).o" 2> "$obj/log"; then
    echo "aarch64: $f does not compile:"; head -20 "$obj/log"; failed=1
  fi
done
[[ $failed == 0 ]] && echo "aarch64: all $n sources compile"
exit $failed
