# --preset resolves to the documented parameters (explicit options win) and run.json records them;
# --precision is validated, resolved and recorded, also where ONEDNN_MAX_CPU_ISA hides native bf16;
# a YCOR-layout output is evaluated without --gt or --format.
source "$(dirname "$0")/lib.sh"
"$FS" demo -o "$TMP/d" --frames 4 --quiet > /dev/null || fail "demo for input"
in="$TMP/d/demo-input/frames"
[[ -d "$in" ]] || in=$(dirname "$(find "$TMP/d/demo-input" -name '0000.png' | head -1)")
param() { python3 -c "import json,sys; v=json.load(open(sys.argv[1]))['params'][sys.argv[2]]; print(round(v, 4) if isinstance(v, float) else v)" "$1/run.json" "$2"; }
bbk() { python3 -c "import json,sys; print(json.load(open(sys.argv[1]))['backbone'][sys.argv[2]])" "$1/run.json" "$2"; }
check() {  # check OUT KEY EXPECTED
  local got
  got=$(param "$1" "$2")
  [[ "$got" == "$3" ]] && pass "$(basename "$1"): $2 = $3" || fail "$(basename "$1"): $2 = $got, expected $3"
}
W="$SRC/tests/fixtures/mnv2_w035.safetensors"
common=(--size 64 --region-size 16 --k-local 6 --k-global 4 --window 2 -q --backbone mobilenetv2 --weights "$W")
"$FS" segment "$in" -o "$TMP/paper" --preset paper "${common[@]}" || fail "segment --preset paper"
check "$TMP/paper" preset paper
check "$TMP/paper" l2_normalize 0
check "$TMP/paper" cls_weight 0.0
check "$TMP/paper" register_weight 0.0
check "$TMP/paper" weight_by_pixels False
check "$TMP/paper" global_restarts 3
check "$TMP/paper" seeding_trials 0
"$FS" segment "$in" -o "$TMP/def" "${common[@]}" || fail "segment (default preset)"
check "$TMP/def" preset default
check "$TMP/def" l2_normalize 1
check "$TMP/def" weight_by_pixels True
check "$TMP/def" global_restarts 20
check "$TMP/def" seeding_trials 0
"$FS" segment "$in" -o "$TMP/trials" --seeding-trials 32 "${common[@]}" || fail "segment --seeding-trials 32"
check "$TMP/trials" seeding_trials 32
if cmp -s <(cat "$TMP/def"/labels/*.png) <(cat "$TMP/trials"/labels/*.png); then fail "--seeding-trials changed no label"; else pass "--seeding-trials moves labels"; fi
expect_fail 2 "seeding-trials must be 0..1024" -- "$FS" segment "$in" -o "$TMP/x" --seeding-trials -1 "${common[@]}"
expect_fail 2 "seeding-trials must be 0..1024" -- "$FS" segment "$in" -o "$TMP/x" --seeding-trials 5000 "${common[@]}"
# The bank's own seeding (online): recorded in run.json's online section, and it moves labels.
"$FS" segment "$in" -o "$TMP/on0" --online "${common[@]}" || fail "segment --online"
"$FS" segment "$in" -o "$TMP/on32" --online --online-seeding-trials 32 "${common[@]}" || fail "segment --online --online-seeding-trials 32"
for o in on0:0 on32:32; do
  python3 -c "import json,sys; sys.exit(json.load(open(sys.argv[1]))['online']['seeding_trials'] != int(sys.argv[2]))" "$TMP/${o%%:*}/run.json" "${o##*:}" &&
    pass "${o%%:*}: online.seeding_trials = ${o##*:}" || fail "${o%%:*}: online.seeding_trials not ${o##*:}"
done
expect_fail 2 "online seeding trials must be 0..1024" -- "$FS" segment "$in" -o "$TMP/x" --online --online-seeding-trials 2000 "${common[@]}"
check "$TMP/def" cls_weight 0.1
"$FS" segment "$in" -o "$TMP/paper_l2" --preset paper --l2-normalize 1 "${common[@]}" || fail "segment --preset paper --l2-normalize 1"
check "$TMP/paper_l2" l2_normalize 1
check "$TMP/paper_l2" cls_weight 0.0
expect_fail 2 "unknown --preset 'fast'" -- "$FS" segment "$in" -o "$TMP/x" --preset fast
# --layer-weights: recorded, applied (other labels than equal parts), checked against the backbone.
python3 -c "import json,sys; v=json.load(open(sys.argv[1]))['params']['layer_weights']; sys.exit(v != 'equal')" "$TMP/def/run.json" \
  && pass "default: layer_weights equal" || fail "default layer_weights not recorded as equal"
"$FS" segment "$in" -o "$TMP/lw" --layer-weights 4,1,0.25 "${common[@]}" || fail "segment --layer-weights 4,1,0.25"
python3 -c "import json,sys; v=json.load(open(sys.argv[1]))['params']['layer_weights']; sys.exit(v != [4.0, 1.0, 0.25])" "$TMP/lw/run.json" \
  && pass "layer_weights recorded" || fail "layer_weights not recorded"
if cmp -s <(cat "$TMP/def"/labels/*.png) <(cat "$TMP/lw"/labels/*.png); then fail "--layer-weights changed no label"; else pass "--layer-weights moves labels"; fi
expect_fail 2 "features have 3 parts" -- "$FS" segment "$in" -o "$TMP/x" --layer-weights 1,1 "${common[@]}"
expect_fail 2 "finite and >= 0" -- "$FS" segment "$in" -o "$TMP/x" --layer-weights 1,-1,1 "${common[@]}"
expect_fail 2 "must not all be 0" -- "$FS" segment "$in" -o "$TMP/x" --layer-weights 0,0,0 "${common[@]}"
expect_fail 105 "not a comma-separated list of numbers" -- "$FS" segment "$in" -o "$TMP/x" --layer-weights 1,x,1 "${common[@]}"
# Precision: recorded as resolved; bad values refused; bf16 forced where oneDNN has no native bf16
# still runs, with a warning.
"$FS" segment "$in" -o "$TMP/fp32" --precision fp32 "${common[@]}" || fail "segment --precision fp32"
[[ $(bbk "$TMP/fp32" precision) == fp32 ]] && pass "fp32 recorded" || fail "precision not fp32"
[[ -n $(bbk "$TMP/fp32" isa) ]] && pass "isa recorded: $(bbk "$TMP/fp32" isa)" || fail "isa missing"
expect_fail 2 "unknown --precision 'fp16'" -- "$FS" segment "$in" -o "$TMP/x" --precision fp16 "${common[@]}"
ONEDNN_MAX_CPU_ISA=AVX512_CORE "$FS" segment "$in" -o "$TMP/capped" "${common[@]}" 2> "$TMP/capped.err" || fail "segment with capped ISA"
[[ $(bbk "$TMP/capped" precision) == fp32 ]] && pass "auto -> fp32 without native bf16" || fail "auto did not pick fp32 without native bf16"
if grep -q avx512 /proc/cpuinfo; then
  ONEDNN_MAX_CPU_ISA=AVX512_CORE "$FS" segment "$in" -o "$TMP/forced" --precision bf16 "${common[@]}" 2> "$TMP/forced.err" \
    || fail "forced bf16 on a capped ISA"
  grep -q "emulated and slow" "$TMP/forced.err" && pass "forced bf16 warns" || fail "no emulation warning: $(cat "$TMP/forced.err")"
  [[ $(bbk "$TMP/forced" precision) == bf16 ]] && pass "forced bf16 recorded" || fail "forced bf16 not recorded"
else
  echo "skipped: forced bf16 under a capped ISA (this CPU has no AVX-512, oneDNN has no bf16 kernels here)"
fi
# Below AVX-512 (ONEDNN_MAX_CPU_ISA=AVX2 on any x86-64 CPU with it; AVX2-only robot computers) oneDNN
# has no bf16 kernels at all: forced bf16 runs fp32, says so, and run.json records both.
ONEDNN_MAX_CPU_ISA=AVX2 "$FS" segment "$in" -o "$TMP/avx2" --precision bf16 "${common[@]}" 2> "$TMP/avx2.err" \
  || fail "forced bf16 with oneDNN capped at AVX2: $(cat "$TMP/avx2.err")"
grep -q "no bf16 kernels on this CPU" "$TMP/avx2.err" && pass "forced bf16 without bf16 kernels warns" || fail "no warning: $(cat "$TMP/avx2.err")"
[[ $(bbk "$TMP/avx2" precision) == fp32 && $(bbk "$TMP/avx2" precision_requested) == bf16 ]] \
  && pass "run.json: bf16 requested, fp32 run" || fail "run.json precision $(bbk "$TMP/avx2" precision) / $(bbk "$TMP/avx2" precision_requested)"
ONEDNN_MAX_CPU_ISA=AVX2 "$FS" features "$in/0000.png" --backbone mobilenetv2 --weights "$W" -o "$TMP/f2.npy" --precision bf16 2> "$TMP/feat2.err" \
  || fail "features --precision bf16 capped at AVX2: $(cat "$TMP/feat2.err")"
grep -q "precision fp32, isa avx2" "$TMP/feat2.err" && pass "features: bf16 asked, fp32 on avx2" || fail "features stderr: $(cat "$TMP/feat2.err")"
ONEDNN_MAX_CPU_ISA=AVX2 "$FS" --version | grep -q "ISA avx2, bf16 not available (runs fp32), --precision auto -> fp32" \
  && pass "--version: no bf16 kernels under AVX2" || fail "--version under AVX2: $(ONEDNN_MAX_CPU_ISA=AVX2 "$FS" --version)"
"$FS" features "$in/0000.png" --backbone mobilenetv2 --weights "$W" -o "$TMP/f.npy" --precision fp32 2> "$TMP/feat.err" || fail "features"
grep -q "precision fp32, isa " "$TMP/feat.err" && pass "features prints precision and isa" || fail "features stderr: $(cat "$TMP/feat.err")"
# YCOR layout: iidNNNNNN/{rgb.jpg, labels.png (palette indices)}, classes.txt above; eval finds it all.
y="$TMP/ycor/yamaha_v0/train"
python3 - "$y" "$in" <<'PY'
import os, shutil, struct, sys, zlib
root, frames = sys.argv[1], sys.argv[2]
os.makedirs(root, exist_ok=True)
open(os.path.join(root, "..", "..", "classes.txt"), "w").write("0 void 0 0 0\n1 trail 210 180 140\n2 grass 124 252 0\n")
def chunk(t, b): return struct.pack(">I", len(b)) + t + b + struct.pack(">I", zlib.crc32(t + b) & 0xffffffff)
w, h = 480, 360  # the demo frames' size; an 8-bit palette PNG written here, by hand
for i in range(3):
    d = os.path.join(root, "iid%06d" % (3 * i)); os.makedirs(d)
    shutil.copy(os.path.join(frames, "%04d.png" % i), os.path.join(d, "rgb.png"))
    rows = b"".join(b"\0" + bytes((0 if y < 30 else 1 if y < 180 else 2) for x in range(w)) for y in range(h))
    png = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 3, 0, 0, 0)) + \
          chunk(b"PLTE", bytes([255, 255, 255, 1, 2, 3, 9, 9, 9])) + chunk(b"IDAT", zlib.compress(rows)) + chunk(b"IEND", b"")
    open(os.path.join(d, "labels.png"), "wb").write(png)
PY
"$FS" segment "$y" -o "$TMP/yout" --size 64 --region-size 16 --k-local 6 --k-global 4 -q || fail "segment YCOR folder"
n=$(ls "$TMP/yout/labels" | wc -l)
[[ $n == 3 ]] && pass "3 YCOR frames segmented ($(ls "$TMP/yout/labels" | tr '\n' ' '))" || fail "$n label files for 3 YCOR frames"
if "$FS" eval --pred "$TMP/yout" > "$TMP/yeval.txt"; then pass "eval without --gt/--format on YCOR"; else fail "eval on YCOR: $(cat "$TMP/yeval.txt")"; fi
python3 -c "import json,sys; j=json.load(open(sys.argv[1])); sys.exit(0 if j['eval']['format']=='ycor' and set(j['temporal']['per_class'])=={'trail','grass'} else 1)" \
  "$TMP/yout/metrics.json" && pass "YCOR classes from the palette indices" || fail "YCOR metrics wrong: $(cat "$TMP/yout/metrics.json")"
finish
