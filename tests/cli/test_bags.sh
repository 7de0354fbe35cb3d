# Bags in and out (ROS 1 .bag, MCAP, rosbag2 sqlite3 and folders), on fixtures written by
# independent tools (tests/fixtures/bags: @mcap/core, python3-rosbag, Python's sqlite3).
source "$(dirname "$0")/lib.sh"
PY=/usr/bin/python3
fx="$TMP/fx"
bash "$SRC/tests/fixtures/bags/make_all.sh" "$fx" >/dev/null || { fail "writing the bag fixtures"; finish; }
Q=(-q --size 128 --region-size 16)
P=("${Q[@]}" --window 8 --k-local 10 --k-global 5)
"$FS" segment "$fx/png" -o "$TMP/ref_png" "${P[@]}" || fail "segment the PNG frames"
"$FS" segment "$fx/jpg" -o "$TMP/ref_jpg" "${P[@]}" || fail "segment the JPEG frames"

# same_labels OUT REF: every frame's labels equal, in order.
same_labels() {
  $PY - "$1" "$2" <<'PYEOF'
import json, sys
import numpy as np
from PIL import Image
def load(d):
    r = json.load(open(d + "/run.json"))
    return [np.array(Image.open(d + "/" + f["labels"])) for f in r["frames"]]
a, b = load(sys.argv[1]), load(sys.argv[2])
sys.exit(0 if len(a) == len(b) > 0 and all((x == y).all() for x, y in zip(a, b)) else 1)
PYEOF
}
check_bag() {  # check_bag NAME BAG REF [--topic T]
  local name="$1" bag="$2" ref="$3"
  shift 3
  if ! "$FS" segment "$bag" -o "$TMP/o_$name" "${P[@]}" "$@"; then fail "segment $name"; return; fi
  if same_labels "$TMP/o_$name" "$ref"; then pass "$name: labels identical to the same frames as image files"; else fail "$name: labels differ from the image files'"; fi
}
check_bag mcap_zstd "$fx/rgb8_zstd.mcap" "$TMP/ref_png"
check_bag mcap_lz4 "$fx/rgb8_lz4.mcap" "$TMP/ref_png"
check_bag mcap_no_summary "$fx/rgb8_nosummary.mcap" "$TMP/ref_png"
check_bag mcap_out_of_order "$fx/shuffled.mcap" "$TMP/ref_png"
check_bag mcap_folder "$fx/split_mcap" "$TMP/ref_png"
check_bag mcap_png_compressed "$fx/multi.mcap" "$TMP/ref_png" --topic /right/image/compressed
check_bag mcap_jpeg_compressed "$fx/multi.mcap" "$TMP/ref_jpg" --topic /right/jpeg/compressed
for c in none bz2 lz4 unindexed; do
  check_bag "ros1_$c" "$fx/ros1_$c.bag" "$TMP/ref_png" --topic /camera/image_raw
done
check_bag ros1_compressed "$fx/ros1_lz4.bag" "$TMP/ref_jpg" --topic /camera/image/compressed
check_bag db3_humble "$fx/humble.db3" "$TMP/ref_png" --topic /camera/image_raw
check_bag db3_foxy_big_endian "$fx/foxy_big_endian.db3" "$TMP/ref_png" --topic /camera/image_raw
check_bag db3_compressed "$fx/humble.db3" "$TMP/ref_jpg" --topic /camera/image/compressed
check_bag db3_folder "$fx/split_db3" "$TMP/ref_png" --topic /camera/image_raw

# run.json: stamps (header stamp = 100+i s + i us), input naming bag/topic/index, label names.
if $PY - "$TMP/o_mcap_zstd/run.json" "$fx/rgb8_zstd.mcap" <<'PYEOF'
import json, sys
r = json.load(open(sys.argv[1]))
fr = r["frames"]
assert len(fr) == 16, len(fr)
for i, f in enumerate(fr):
    assert f["stamp_ns"] == (100 + i) * 10**9 + i * 1000, f
    assert f["input"] == sys.argv[2] + "#/camera/image_raw#%d" % i, f["input"]
    assert f["topic"] == "/camera/image_raw" and f["message_index"] == i and f["frame_id"] == "camera_optical", f
    assert f["labels"] == "labels/camera_image_raw_%06d.png" % i, f["labels"]
PYEOF
then pass "run.json: stamp_ns, input (bag#topic#index), topic, message_index, label names"; else fail "run.json frame records"; fi
"$FS" segment "$fx/ros1_bz2.bag" --topic /camera/image_raw --stride 3 -o "$TMP/stride" "${P[@]}" || fail "--stride on a bag"
$PY -c "
import json,sys; f=json.load(open('$TMP/stride/run.json'))['frames']
assert [x['message_index'] for x in f]==[0,3,6,9,12,15], f
assert [x['stamp_ns'] for x in f]==[(100+i)*10**9+i*1000 for i in (0,3,6,9,12,15)]" && pass "--stride keeps every 3rd message, stamps from the headers" || fail "--stride on a bag"

# Topic choice: the only image topic by default, else an error listing them with type and count.
expect_fail 2 "/right/jpeg/compressed (sensor_msgs/msg/CompressedImage, 16 messages)" -- "$FS" segment "$fx/multi.mcap" -o "$TMP/t1" "${P[@]}"
"$FS" segment "$fx/multi.mcap" --topic left/image_raw -o "$TMP/t0" "${P[@]}" && same_labels "$TMP/t0" "$TMP/ref_png" &&
  pass "--topic without the leading slash" || fail "--topic left/image_raw"
out=$("$FS" info "$fx/crc_mismatch.mcap") && grep -q "unreadable: .*CRC mismatch" <<<"$out" &&
  pass "info on a bag with a corrupt chunk lists its topics" || fail "info on a corrupt chunk: $out"
expect_fail 3 "topic /nope not found" -- "$FS" segment "$fx/multi.mcap" --topic /nope -o "$TMP/t2" "${P[@]}"
expect_fail 3 "not an image" -- "$FS" segment "$fx/multi.mcap" --topic /status -o "$TMP/t3" "${P[@]}"
expect_fail 3 "no image topic" -- "$FS" segment "$fx/no_images.mcap" -o "$TMP/t4" "${P[@]}"

# info: every topic with type, count, first image's size and encoding.
for bag in multi.mcap ros1_lz4.bag humble.db3 split_db3 rgb8_nosummary.mcap; do
  out=$("$FS" info "$fx/$bag") || { fail "info $bag"; continue; }
  ok=1
  case $bag in
    multi.mcap) for s in "sensor_msgs/msg/Image" "160x120 rgb8" "/right/image/compressed" "160x120 png" "/status" "std_msgs/msg/String"; do grep -qF -- "$s" <<<"$out" || ok=0; done ;;
    ros1_lz4.bag) for s in "sensor_msgs/Image" "sensor_msgs/CompressedImage" "160x120 jpeg" "std_msgs/String"; do grep -qF -- "$s" <<<"$out" || ok=0; done ;;
    *) grep -qE "/camera/image_raw +sensor_msgs/msg/Image +16 +160x120 rgb8" <<<"$out" || ok=0 ;;
  esac
  [[ $ok == 1 ]] && pass "info $bag" || fail "info $bag: $out"
done
"$FS" info --json "$fx/encodings.mcap" | $PY -c "
import json,sys; t={x['name']:x for x in json.load(sys.stdin)['topics']}
assert t['/enc/bayer_gbrg8']['first_image']=={'width':64,'height':48,'encoding':'bayer_gbrg8'}, t
assert len(t)==13 and all(x['count']==1 for x in t.values())
assert t['/enc/yuv422']['first_image']=={'width':64,'height':48,'encoding':'yuv422'}, t" && pass "info --json" || fail "info --json"

# --output-bag: read back by @mcap/core (indexed + streamed, CRCs), labels bit-equal to the PNGs.
check_output_bag() {  # check_output_bag OUTDIR BAG STAMP0_NS STAMP_STEP_NS FRAME_ID
  node "$SRC/tests/fixtures/bags/read_mcap.js" "$2" > "$TMP/readback.json" || { fail "@mcap/core cannot read $2"; return; }
  if $PY - "$1" "$TMP/readback.json" "$3" "$4" "$5" <<'PYEOF'
import json, sys
import numpy as np
from PIL import Image
outdir, rb, s0, ds, frame_id = sys.argv[1], json.load(open(sys.argv[2])), int(sys.argv[3]), int(sys.argv[4]), sys.argv[5]
run = json.load(open(outdir + "/run.json"))
assert rb["profile"] == "ros2" and rb["chunk_compression"] == ["zstd"], rb
ch = {c["topic"]: c for c in rb["channels"]}
assert ch["/frontier_seg/labels"]["schema"] == "sensor_msgs/msg/Image" and ch["/frontier_seg/labels"]["encoding"] == "ros2msg"
assert ch["/frontier_seg/overlay"]["schema"] == "sensor_msgs/msg/CompressedImage" and ch["/frontier_seg/labels"]["message_encoding"] == "cdr"
lab = [m for m in rb["messages"] if m["topic"] == "/frontier_seg/labels"]
ov = [m for m in rb["messages"] if m["topic"] == "/frontier_seg/overlay"]
assert len(lab) == len(ov) == len(run["frames"]) == rb["statistics"]["messages"] // 2 == rb["streamed"] // 2
for i, (m, o, f) in enumerate(zip(lab, ov, run["frames"])):
    want = s0 + i * ds if ds else f["stamp_ns"]
    assert int(m["stamp_ns"]) == want == f["stamp_ns"], (m, want, f)
    assert m["frame_id"] == frame_id and o["frame_id"] == frame_id, m
    assert o["format"] == "jpeg" and o["jpeg_magic"], o
    png = np.array(Image.open(outdir + "/" + f["labels"])).astype(np.uint64).ravel()
    assert m["encoding"] == "mono16" and m["width"] * m["height"] == png.size and m["step"] == 2 * m["width"] and m["is_bigendian"] == 0, m
    assert int(m["weighted_sum"]) == int((png * (np.arange(png.size) % 7 + 1)).sum()), "label pixels differ"
PYEOF
  then pass "--output-bag $2: @mcap/core reads it; labels, stamps, frame_id, overlays"; else fail "--output-bag $2 contents"; fi
}
"$FS" segment "$fx/ros1_lz4.bag" --topic /camera/image_raw -o "$TMP/ob1" "${P[@]}" --output-bag "$TMP/ob1/labels.mcap" || fail "segment --output-bag (ROS 1)"
check_output_bag "$TMP/ob1" "$TMP/ob1/labels.mcap" 0 0 camera_optical
"$FS" segment "$fx/png" -o "$TMP/ob2" "${P[@]}" --fps 5 --output-bag "$TMP/labels_png.mcap" || fail "segment --output-bag (PNG frames)"
check_output_bag "$TMP/ob2" "$TMP/labels_png.mcap" 0 200000000 ""
"$FS" stream "$fx/humble.db3" --topic /camera/image_raw -o "$TMP/ob3" --size 128 --region-size 16 --window 4 --k-local 10 --k-global 5 --output-bag "$TMP/ob3/live.mcap" 2>/dev/null || fail "stream --output-bag (db3)"
check_output_bag "$TMP/ob3" "$TMP/ob3/live.mcap" 0 0 camera_optical
# A run that fails leaves no bag, not even a temporary one.
expect_fail 3 "message 1" -- "$FS" segment "$fx/bad_step.mcap" -o "$TMP/ob4" "${P[@]}" --output-bag "$TMP/ob4.mcap"
[[ ! -e "$TMP/ob4.mcap" && ! -e "$TMP/ob4/run.json" ]] && pass "failed run: no output bag, no run.json" || fail "failed run left outputs"
no_temp_files "$TMP"

# The bad-input matrix for bags: exit 3, the bag, the topic and the message index named.
head -c 500000 "$fx/rgb8_zstd.mcap" > "$fx/truncated.mcap"
head -c 300000 "$fx/ros1_none.bag" > "$fx/truncated.bag"
{ printf 'XXXX'; tail -c +5 "$fx/rgb8_zstd.mcap"; } > "$fx/bad_magic.mcap"
{ printf '#ROSBAG V1.2\n'; tail -c +14 "$fx/ros1_none.bag"; } > "$fx/old_version.bag"
head -c 4000 /dev/urandom > "$fx/garbage.db3"
expect_fail 3 "truncated.mcap: topic /camera/image_raw, reading message" -- "$FS" segment "$fx/truncated.mcap" -o "$TMP/b1" "${P[@]}"
expect_fail 3 "truncated" -- "$FS" segment "$fx/truncated.bag" --topic /camera/image_raw -o "$TMP/b2" "${P[@]}"
expect_fail 3 "bad_magic.mcap: not an MCAP file (bad magic)" -- "$FS" segment "$fx/bad_magic.mcap" -o "$TMP/b3" "${P[@]}"
expect_fail 3 "not supported (expected 2.0)" -- "$FS" segment "$fx/old_version.bag" -o "$TMP/b4" "${P[@]}"
expect_fail 3 "garbage.db3" -- "$FS" segment "$fx/garbage.db3" -o "$TMP/b5" "${P[@]}"
expect_fail 3 "crc_mismatch.mcap: topic /camera/image_raw, reading message 0: chunk record at offset" -- "$FS" segment "$fx/crc_mismatch.mcap" -o "$TMP/b6" "${P[@]}"
grep -q "CRC mismatch" <<<"$("$FS" segment "$fx/crc_mismatch.mcap" -o "$TMP/b6" "${P[@]}" 2>&1)" && pass "CRC mismatch reported" || fail "CRC mismatch not reported"
expect_fail 3 "unknown compression 'brotli'" -- "$FS" segment "$fx/unknown_compression.mcap" -o "$TMP/b7" "${P[@]}"
expect_fail 3 "bad_step.mcap#/camera/image_raw#1: topic /camera/image_raw, message 1: image step 479 is smaller than width 160" -- "$FS" segment "$fx/bad_step.mcap" -o "$TMP/b8" "${P[@]}"
expect_fail 3 "message 1: image data is 57120 bytes, shorter than step 480 x height 120" -- "$FS" segment "$fx/short_data.mcap" -o "$TMP/b9" "${P[@]}"
expect_fail 3 "message 1: unknown image encoding 'yuv999'" -- "$FS" segment "$fx/unknown_encoding.mcap" -o "$TMP/b10" "${P[@]}"
expect_fail 3 "info.mcap" -- "$FS" info "$fx/info.mcap"
for b in b1 b2 b3 b4 b5 b6 b7 b8 b9 b10; do [[ -e "$TMP/$b/run.json" ]] && fail "$b: run.json after a failed run"; done
pass "no run.json after any failed bag run"
# --skip-bad: the bad message skipped and recorded; the good ones segmented.
for bad in bad_step short_data unknown_encoding; do
  if "$FS" segment "$fx/$bad.mcap" -o "$TMP/s_$bad" "${Q[@]}" --k-local 4 --k-global 3 --skip-bad 2>/dev/null &&
     $PY -c "
import json; r=json.load(open('$TMP/s_$bad/run.json'))
assert [f['message_index'] for f in r['frames']]==[0,2], r['frames']
assert r['skipped']==['$fx/$bad.mcap#/camera/image_raw#1'], r['skipped']"; then
    pass "--skip-bad $bad: message 1 skipped and recorded"
  else fail "--skip-bad $bad"; fi
done
"$FS" segment "$fx/truncated.mcap" -o "$TMP/s_trunc" "${P[@]}" --skip-bad 2>/dev/null &&
  $PY -c "
import json; r=json.load(open('$TMP/s_trunc/run.json')); assert 0 < len(r['frames']) < 16 and len(r['skipped'])==1, r['skipped']" &&
  pass "--skip-bad on a truncated bag: the frames before the cut, the cut recorded" || fail "--skip-bad truncated bag"
finish
