# What a run loads: on PNG frames neither OpenCV's imgcodecs / videoio (Debian's pull in ~240
# libraries, 0.19 s at every start) nor FFmpeg (~120, 0.06 s), nor the modules that hold them
# (src/io/modules.hpp); an .mp4 output, a video input or another image format loads its module,
# and the run still works. Seen through the dynamic loader's log.
source "$(dirname "$0")/lib.sh"
"$FS" demo -o "$TMP/demo" --frames 6 --size 96 --region-size 16 --quiet >/dev/null || fail "demo"
frames="$TMP/demo/demo-input/frames"
loaded() { grep -o 'file=[^ ]*' "$1" | sort -u; }
LD_DEBUG=files "$FS" segment "$frames" -o "$TMP/png" --size 96 --region-size 16 -q 2> "$TMP/png.log" >/dev/null &&
  pass "segment on PNG frames" || fail "segment on PNG frames failed: $(tail -3 "$TMP/png.log")"
for lib in libopencv_imgcodecs libopencv_videoio libopencv_ximgproc libavformat libavcodec libfrontier_seg_opencv libfrontier_seg_video; do
  loaded "$TMP/png.log" | grep -q "$lib" && fail "a PNG run loaded $lib" || pass "a PNG run does not load $lib"
done
loaded "$TMP/png.log" | grep -q libfrontier_seg.so && pass "the log names the libraries it loads" || fail "no loader log (LD_DEBUG ignored?)"
LD_DEBUG=files "$FS" segment "$frames" -o "$TMP/vid" --size 96 --region-size 16 -q --video "$TMP/out.mp4" 2> "$TMP/vid.log" >/dev/null &&
  pass "segment --video" || fail "segment --video failed: $(tail -3 "$TMP/vid.log")"
loaded "$TMP/vid.log" | grep -q libfrontier_seg_opencv && pass "--video loads the OpenCV module" || fail "--video did not load the module"
[[ -s "$TMP/out.mp4" ]] && pass "the video is written" || fail "no video"
LD_DEBUG=files "$FS" segment "$TMP/out.mp4" -o "$TMP/fromvid" --size 96 --region-size 16 -q 2> "$TMP/in.log" >/dev/null &&
  pass "segment on the video" || fail "segment on the video failed: $(tail -3 "$TMP/in.log")"
loaded "$TMP/in.log" | grep -q libfrontier_seg_video && pass "a video input loads the video module" || fail "no video module loaded"
loaded "$TMP/in.log" | grep -q libfrontier_seg_opencv && fail "a video input loaded the OpenCV module" || pass "a video input does not load the OpenCV module"
n=$(ls "$TMP/fromvid/labels" | wc -l); [[ $n -eq 6 ]] && pass "6 frames from the video" || fail "$n frames from the video"
# BMP, TIFF, lossless WebP and PPM folders: decoded by OpenCV through the module, the PNG frames' labels.
for fmt in bmp tif webp ppm; do
  mkdir -p "$TMP/$fmt"
  for f in "$frames"/*.png; do /usr/bin/python3 - "$f" "$TMP/$fmt/$(basename "${f%.png}").$fmt" <<'PY'
import sys
from PIL import Image
Image.open(sys.argv[1]).convert("RGB").save(sys.argv[2], lossless=True)
PY
  done
  "$FS" segment "$TMP/$fmt" -o "$TMP/${fmt}out" --size 96 --region-size 16 -q && pass "segment on a folder of .$fmt frames" ||
    fail "segment on .$fmt frames"
  cmp -s <(cd "$TMP/png/labels" && cat *) <(cd "$TMP/${fmt}out/labels" && cat *) && pass ".$fmt frames: the PNG frames' labels" ||
    fail ".$fmt frames gave other labels"
done
finish
