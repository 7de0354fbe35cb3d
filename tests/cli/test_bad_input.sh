# The bad-input matrix of `segment` and `eval`: every case exits non-zero with a message naming
# the file or parameter, never crashes, and leaves no half-written output.
source "$(dirname "$0")/lib.sh"
"$FS" demo -o "$TMP/d" --frames 3 --quiet >/dev/null || fail "demo for fixtures"
frames="$TMP/d/demo-input/frames"

expect_fail 3 "$TMP/nope" -- "$FS" segment "$TMP/nope" -o "$TMP/o1" -q
mkdir -p "$TMP/empty"
expect_fail 3 "holds no images" -- "$FS" segment "$TMP/empty" -o "$TMP/o2" -q
mkdir -p "$TMP/corrupt" && cp "$frames/0000.png" "$TMP/corrupt/1.png" && echo garbage > "$TMP/corrupt/2.png" && cp "$frames/0001.png" "$TMP/corrupt/3.png"
expect_fail 3 "2.png" -- "$FS" segment "$TMP/corrupt" -o "$TMP/o3" -q --size 128 --region-size 16
[[ ! -e "$TMP/o3/run.json" ]] && pass "no run.json after a failed run" || fail "run.json written by a failed run"
if "$FS" segment "$TMP/corrupt" -o "$TMP/o4" -q --skip-bad --size 128 --region-size 16 --k-local 10 --k-global 5 2>/dev/null; then
  grep -q "2.png" "$TMP/o4/run.json" && pass "--skip-bad records the bad frame" || fail "skipped frame not in run.json"
else fail "--skip-bad run failed"; fi
# Damaged PNG / JPEG (a real file cut short): skipped with our message alone — libpng's and
# libjpeg's own handlers print to stderr, which the library must not let them do.
mkdir -p "$TMP/cut" && cp "$frames/0000.png" "$TMP/cut/1.png" && head -c 600 "$frames/0001.png" > "$TMP/cut/2.png" && cp "$frames/0002.png" "$TMP/cut/4.png"
printf '\xff\xd8\xff\xe0\x00\x10JFIF\x00\x01\x01\x00\x00\x01\x00\x01\x00\x00' > "$TMP/cut/3.jpg"
err=$("$FS" segment "$TMP/cut" -o "$TMP/o4b" -q --skip-bad --size 128 --region-size 16 --k-local 10 --k-global 5 --threads 64 2>&1 >/dev/null)
rc=$?
if [[ $rc -eq 0 ]] && [[ $(grep -c . <<<"$err") -eq 2 ]] && ! grep -qv "^frontier-seg: warning: skipping $TMP/cut/[23]\.\(png\|jpg\): cannot decode image" <<<"$err"; then
  pass "damaged PNG / JPEG skipped with our own message only: $err"
else fail "damaged PNG / JPEG: exit $rc, stderr: $err"; fi
# The same under `stream`: -q leaves only the warnings; the live line ends before each warning.
err=$("$FS" stream "$TMP/cut" -o "$TMP/o4c" -q --skip-bad --size 128 --region-size 16 --k-local 10 --k-global 5 --window 1 2>&1 >/dev/null)
if [[ $? -eq 0 ]] && [[ $(grep -c . <<<"$err") -eq 2 ]] && ! grep -qv "^frontier-seg: warning: skipping" <<<"$err"; then
  pass "stream -q: the skipped frames' warnings only"
else fail "stream -q stderr: $err"; fi
err=$("$FS" stream "$TMP/cut" -o "$TMP/o4d" --skip-bad --size 128 --region-size 16 --k-local 10 --k-global 5 --window 1 2>&1 >/dev/null)
if [[ $(grep -c "^frontier-seg: warning: skipping" <<<"$err") -eq 2 ]] && grep -q "^frontier-seg: 2 frames" <<<"$err" && [[ "$err" != *$'\r'* ]]; then
  pass "stream into a log: warnings and the summary each on a line of their own, no carriage returns"
else fail "stream stderr: $err"; fi
echo "not a video" > "$TMP/clip.mp4"
expect_fail 3 "cannot open as a video" -- "$FS" segment "$TMP/clip.mp4" -o "$TMP/o5" -q
head -c 3000 /dev/urandom > "$TMP/trunc.avi"
expect_fail 3 "trunc.avi" -- "$FS" segment "$TMP/trunc.avi" -o "$TMP/o6" -q
touch "$TMP/afile"
expect_fail 4 "$TMP/afile/out" -- "$FS" segment "$frames" -o "$TMP/afile/out" -q
expect_fail 2 "--k-local" -- "$FS" segment "$frames" -o "$TMP/o7" --k-local 0 -q
expect_fail 2 "--k-global" -- "$FS" segment "$frames" -o "$TMP/o7" --k-global -3 -q
expect_fail 2 "--window" -- "$FS" segment "$frames" -o "$TMP/o7" --window 0 -q
expect_fail 2 "--size" -- "$FS" segment "$frames" -o "$TMP/o7" --size 0 -q
expect_fail 2 "--region-size" -- "$FS" segment "$frames" -o "$TMP/o7" --region-size 0 -q
expect_fail 2 "too small for the color backbone" -- "$FS" segment "$frames" -o "$TMP/o7" --size 8 --region-size 4 -q
expect_fail 2 "unknown backbone" -- "$FS" segment "$frames" -o "$TMP/o7" --backbone resnet -q
# K larger than the data is not an error: it is capped with a warning.
if err=$("$FS" segment "$frames/0000.png" -o "$TMP/o8" -q --size 64 --region-size 16 --k-local 500 --k-global 300 2>&1); then
  grep -q "warning" <<<"$err" && pass "K capped with a warning" || fail "no warning when K exceeds the data: $err"
else fail "K > points failed: $err"; fi

# weights of the wrong architecture, truncated, missing
expect_fail 5 "not a torchvision mobilenet_v2" -- "$FS" segment "$frames" -o "$TMP/w1" -q --backbone mobilenetv2 --weights "$SRC/tests/fixtures/dinov2_reg4.safetensors"
head -c 5000 "$SRC/tests/fixtures/dinov2_reg4.safetensors" > "$TMP/cut.safetensors"
expect_fail 5 "cut.safetensors" -- "$FS" segment "$frames" -o "$TMP/w2" -q --backbone dinov2 --weights "$TMP/cut.safetensors"
expect_fail 5 "dinov2-with-registers-base" -- env HOME="$TMP/nohome" HF_HOME="$TMP/nohf" "$FS" segment "$frames" -o "$TMP/w3" -q --backbone dinov2
# a real video cut in half: the container index is gone, so it does not open
"$FS" segment "$frames" -o "$TMP/v" -q --size 64 --region-size 16 --video "$TMP/clip.mp4" || fail "writing a test video"
head -c $(( $(stat -c %s "$TMP/clip.mp4") / 2 )) "$TMP/clip.mp4" > "$TMP/half.mp4"
expect_fail 3 "half.mp4" -- "$FS" segment "$TMP/half.mp4" -o "$TMP/v2" -q
# disk full: a 48 KB tmpfs as OUTDIR (needs mount rights; said and skipped otherwise)
mkdir -p "$TMP/full"
if mount -t tmpfs -o size=48k tmpfs "$TMP/full" 2>/dev/null; then
  expect_fail 4 "No space left" -- "$FS" segment "$frames" -o "$TMP/full/out" -q --overlay
  no_temp_files "$TMP/full"
  [[ ! -e "$TMP/full/out/run.json" ]] && pass "no run.json on a full disk" || fail "run.json written on a full disk"
  umount "$TMP/full"
else
  echo "note: cannot mount a tmpfs here; the disk-full row was not exercised"
fi

# eval
expect_fail 3 "run.json" -- "$FS" eval --pred "$TMP/empty" --format camvid
expect_fail 3 "no ground truth" -- "$FS" eval --pred "$TMP/d" --format ids --gt "$TMP/empty"
expect_fail 2 "unknown --format" -- "$FS" eval --pred "$TMP/d" --format foo
printf '0 sky 1 2 3\n' > "$TMP/cm.txt"
expect_fail 3 "unknown label colour" -- "$FS" eval --pred "$TMP/d" --format color --colormap "$TMP/cm.txt" --gt "$TMP/d/demo-input/frames"
mkdir -p "$TMP/gtsmall" && for f in "$TMP"/d/demo-input/gt/*.png; do python3 - "$f" "$TMP/gtsmall/$(basename "$f")" <<'PY'
import sys, struct, zlib
# A 2x2 8-bit grey PNG written by hand: the right name, the wrong size.
def chunk(t, d): return struct.pack(">I", len(d)) + t + d + struct.pack(">I", zlib.crc32(t + d) & 0xffffffff)
raw = b"\x00\x00\x00" * 2
png = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", 2, 2, 8, 0, 0, 0, 0)) + chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b"")
open(sys.argv[2], "wb").write(png)
PY
done
expect_fail 3 "is 2x2" -- "$FS" eval --pred "$TMP/d" --format ids --gt "$TMP/gtsmall"
# report before eval: the message says what to run.
expect_fail 3 "run 'frontier-seg eval --pred $TMP/o4' first" -- "$FS" report "$TMP/o4"
finish
