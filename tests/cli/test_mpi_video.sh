# `mpirun -np N frontier-seg segment VIDEO ...`: videos seeked by their packet index
# (src/io/video_source.hpp) give one process's labels on N ranks, with work stealing, a damaged
# packet, a stream without timestamps, and a resume by another rank count.
source "$(dirname "$0")/lib.sh"
source "$(dirname "$0")/mpi_lib.sh"
command -v ffmpeg >/dev/null || { fail "ffmpeg not found (scripts/setup.sh installs it)"; finish; }
# clip OUT ENCODER-OPTIONS...: 24 frames of ffmpeg's test pattern at 160x120.
clip() { local out=$1; shift; ffmpeg -nostdin -hide_banner -loglevel error -y -f lavfi -i testsrc2=size=160x120:rate=25 -frames:v 24 "$@" "$out"; }
# A video with B-frames, short GOPs and gaps in its timestamps (ffmpeg drops every 5th frame):
# ranks seek to their blocks by the packet index, a neighbour takes frames of the slow rank by
# seeking; labels and overlays as one process. The Matroska copy states no frame count, and its
# duration x rate (30) is not its 24 frames: ranks split by the packets' count.
for ext in mp4 mkv; do
  clip "$TMP/clip.$ext" -vf "select='not(eq(mod(n\,5)\,3))'" -fps_mode vfr -c:v libx264 -g 5 -bf 2 -pix_fmt yuv420p ||
    fail "ffmpeg (scripts/setup.sh installs it) could not write the video fixture"
  "$FS" segment "$TMP/clip.$ext" -o "$TMP/vid1$ext" "${P[@]}" || fail "video reference"
done
n=2
for ext in mp4 mkv; do
  if FRONTIER_SEG_TEST_SLOW_RANK=1:150 "${MPIRUN[@]}" -x FRONTIER_SEG_TEST_SLOW_RANK -np $n "$FS" segment "$TMP/clip.$ext" \
       -o "$TMP/vid$n$ext" "${P[@]}" --overlay &&
     same_labels "$TMP/vid$n$ext" "$TMP/vid1$ext" && [[ $(ls "$TMP/vid$n$ext/overlay" | wc -l) == 24 ]] &&
     $PY -c "
import json; a=json.load(open('$TMP/vid$n$ext/run.json'))
m=a['mpi']['per_rank']; taken=[p['frames_taken'] for p in m]; given=[p['frames_given'] for p in m]
assert sum(taken)==sum(given)>0 and given[1]>0, (taken, given)"; then
    pass "np $n on a .$ext video (B-frames, irregular timestamps), rank 1 slow: frames taken by seeking, labels as one process"
  else fail "np $n on a .$ext video with a slow rank"; fi
done
# A damaged packet (one JPEG of an MJPEG AVI zeroed): every reader numbers the frames by the
# packet index, so one process and 2 ranks report the same frame and, with --skip-bad, label the
# same frames; without it the job stops naming the frame.
clip "$TMP/damaged.avi" -c:v mjpeg -q:v 3 -pix_fmt yuvj420p || fail "ffmpeg could not write the MJPEG fixture"
$PY - "$TMP/damaged.avi" <<'PYEOF2'
import sys
p = sys.argv[1]; d = bytearray(open(p, "rb").read())
soi = [i for i in range(len(d) - 2) if d[i] == 0xFF and d[i + 1] == 0xD8 and d[i + 2] == 0xFF]
d[soi[14]:soi[15] - 8] = bytes(soi[15] - 8 - soi[14])
open(p, "wb").write(d)
PYEOF2
expect_fail 3 "damaged.avi#14: video frame does not decode" -- "$FS" segment "$TMP/damaged.avi" -o "$TMP/dm0" "${P[@]}"
"$FS" segment "$TMP/damaged.avi" -o "$TMP/dm1" "${P[@]}" --skip-bad 2>/dev/null || fail "damaged video, --skip-bad, one process"
if "${MPIRUN[@]}" -np 2 "$FS" segment "$TMP/damaged.avi" -o "$TMP/dm2" "${P[@]}" --skip-bad 2>/dev/null &&
   same_labels "$TMP/dm2" "$TMP/dm1" &&
   $PY -c "
import json; a=json.load(open('$TMP/dm1/run.json')); b=json.load(open('$TMP/dm2/run.json'))
assert a['skipped']==b['skipped']==['$TMP/damaged.avi#14'] and len(b['frames'])==23, (a['skipped'], b['skipped'])"; then
  pass "damaged video: frame 14 reported alike by one process and 2 ranks, the other 23 labelled alike"
else fail "damaged video on 2 ranks"; fi
if "${MPIRUN[@]}" -np 2 "$FS" segment "$TMP/damaged.avi" -o "$TMP/dm3" "${P[@]}" 2> "$TMP/dm3.err"; then
  fail "damaged video on 2 ranks without --skip-bad succeeded"
else
  grep -q "damaged.avi#14: video frame does not decode" "$TMP/dm3.err" && pass "damaged video on 2 ranks: the job stops naming the frame" ||
    fail "damaged video on 2 ranks: $(head -c 300 "$TMP/dm3.err")"
fi

# A raw H.264 elementary stream has no timestamps, frame count or duration: ranks split it by its
# packets' count and reach their blocks by decoding from the start (no stealing).
clip "$TMP/raw.h264" -c:v libx264 -g 6 -bf 2 -pix_fmt yuv420p || fail "ffmpeg could not write the raw H.264 fixture"
"$FS" segment "$TMP/raw.h264" -o "$TMP/raw1" "${P[@]}" || fail "raw H.264 reference"
"${MPIRUN[@]}" -np 3 "$FS" segment "$TMP/raw.h264" -o "$TMP/raw3" "${P[@]}" && same_labels "$TMP/raw3" "$TMP/raw1" &&
  pass "np 3 on a raw H.264 stream (no timestamps): split by its packets, labels as one process" || fail "np 3 on a raw H.264 stream"

# Its windows cached by 3 ranks, resumed by one process (which seeks past the cached frames).
"${MPIRUN[@]}" -np 3 "$FS" segment "$TMP/clip.mp4" -o "$TMP/vrs" "${P[@]}" --keep-cache || fail "np 3 video --keep-cache"
rm -rf "$TMP/vrs/labels" "$TMP/vrs/run.json"
"$FS" segment "$TMP/clip.mp4" -o "$TMP/vrs" "${P[@]:1}" --resume --overlay 2> "$TMP/vrs.err" && same_labels "$TMP/vrs" "$TMP/vid1mp4" &&
  [[ $(ls "$TMP/vrs/overlay" | wc -l) == 24 ]] && grep -q "resumed 6 cached windows (24 frames)" "$TMP/vrs.err" &&
  pass "video cached by 3 ranks, resumed by one process: all 6 windows reused, labels identical" || fail "video resume"


finish
