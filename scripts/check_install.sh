#!/usr/bin/env bash
# Installs Frontier-Seg into a temporary prefix, builds examples/ against the installed package
# only (find_package(frontier_seg CONFIG) and pkg-config), and runs both examples on a few frames.
set -euo pipefail
cd "$(dirname "$0")/.."
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
cmake --install build --prefix "$tmp/prefix" >/dev/null
cmake -S examples -B "$tmp/ex" -DCMAKE_PREFIX_PATH="$tmp/prefix" -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build "$tmp/ex" -j"$(nproc)" >/dev/null
PKG_CONFIG_PATH="$tmp/prefix/lib/pkgconfig" pkg-config --cflags --libs frontier_seg >/dev/null
"$tmp/prefix/bin/frontier-seg" demo -o "$tmp/demo" --frames 12 --size 160 --region-size 16 --quiet >/dev/null
"$tmp/prefix/bin/frontier-seg" segment "$tmp/demo/demo-input/frames" -o "$tmp/v" --size 160 --region-size 16 -q --video "$tmp/clip.mp4"
(cd "$tmp" && ./ex/segment_video clip.mp4 "$tmp/sv")
ls "$tmp/sv"/labels_11.png >/dev/null
(cd "$tmp" && ./ex/live_callback "$tmp/demo/demo-input/frames" 12 | tail -2)
[[ -s "$tmp/live_overlay.png" ]]
echo "install + examples: ok"
