#!/usr/bin/env bash
# The quality benchmark: `segment` + `eval` on every visible labelled dataset, 3 seeds each, for
# `--preset paper`, `--preset default` and one row per extra option string given on the command line
# (added to the default preset), printed as one table.
#   bash bench/quality.sh                                    # the two presets
#   bash bench/quality.sh "--l2-normalize 1" "--cls-weight 0.2"   # plus two variants
# Environment: BACKBONE (mobilenetv2), WEIGHTS (../shared/weights/mobilenet_v2_imagenet.safetensors),
# SEEDS ("0 1 2"), PRESETS ("paper default"), DATASETS (all: camvid-0016E5 camvid-Seq05VD camvid-0001TP
# ycor-1 ycor-2 ycor-3 rugd), ONLINE (1: also the default preset with --online --window 10, and two long
# streams whose terrain changes mid-stream: camvid-all = the three CamVid drives one after another,
# ycor-all = the three YCOR chunks), OUT (build/quality),
# FRONTIER_SEG (the binary; build/frontier-seg).
set -euo pipefail
cd "$(dirname "$0")/.."
root=$PWD
data=$(realpath -m "${FRONTIER_SEG_SHARED:-$root/../shared}/data")
[[ -d "$data" ]] || { echo "quality: no shared data at $data" >&2; exit 2; }
bin=${FRONTIER_SEG:-$root/build/frontier-seg}
[[ -x "$bin" ]] || { cmake -S . -B build -DCMAKE_BUILD_TYPE=Release >/dev/null && cmake --build build -j"$(nproc)" --target frontier-seg >/dev/null; }
BACKBONE=${BACKBONE:-mobilenetv2}
WEIGHTS=${WEIGHTS:-$data/../weights/mobilenet_v2_imagenet.safetensors}
SEEDS=${SEEDS:-0 1 2}
PRESETS=${PRESETS-paper default}
DATASETS=${DATASETS:-camvid-0016E5 camvid-Seq05VD camvid-0001TP ycor-1 ycor-2 ycor-3 rugd}
[[ "${ONLINE:-0}" == 1 && "$DATASETS" != *-all* ]] && DATASETS="$DATASETS camvid-all ycor-all"
OUT=${OUT:-$root/build/quality}
mkdir -p "$OUT/lists"
export OMP_WAIT_POLICY=${OMP_WAIT_POLICY:-PASSIVE}

# Frame lists, in the order the datasets define.
camvid() {  # prefix split
  ls "$data/camvid/CamVid/$2/$1"_*.png | sort -V
}
for ds in $DATASETS; do
  case $ds in
    camvid-0016E5) camvid 0016E5 val ;;
    camvid-Seq05VD) camvid Seq05VD test ;;
    camvid-0001TP) camvid 0001TP test ;;
    ycor-[123]) n=${ds#ycor-}; ls -d "$data"/ycor-train/yamaha_v0/train/iid* | sort | sed -n "$(( (n-1)*100+1 )),$(( n*100 ))p" | sed 's|$|/rgb.jpg|' ;;
    rugd) ls "$data"/rugd-sample/RUGD_sample-data/images/*.png | sort ;;
    camvid-all) camvid 0016E5 val; camvid Seq05VD test; camvid 0001TP test ;;
    ycor-all) ls -d "$data"/ycor-train/yamaha_v0/train/iid* | sort | sed 's|$|/rgb.jpg|' ;;
    *) echo "quality: unknown dataset $ds" >&2; exit 2 ;;
  esac > "$OUT/lists/$ds.txt"
done

variants=()
for p in $PRESETS; do variants+=("--preset $p"); done
for v in "$@"; do variants+=("--preset default $v"); done
[[ "${ONLINE:-0}" == 1 ]] && variants+=("--preset default --online --window 10")
results=$OUT/results.jsonl
: > "$results"
start=$(date +%s)
for v in "${variants[@]}"; do
  tag=$(echo "$v" | tr -c 'A-Za-z0-9.\n-' '_' )
  for ds in $DATASETS; do
    for s in $SEEDS; do
      o=$OUT/runs/$tag/$ds/s$s
      rm -rf "$o"
      t0=$(date +%s.%N)
      # shellcheck disable=SC2086
      "$bin" segment "$OUT/lists/$ds.txt" -o "$o" --backbone "$BACKBONE" --weights "$WEIGHTS" --seed "$s" -q $v
      t1=$(date +%s.%N)
      "$bin" eval --pred "$o" > /dev/null
      python3 - "$o" "$v" "$ds" "$s" "$t0" "$t1" >> "$results" <<'PY'
import json, sys
o, v, ds, s, t0, t1 = sys.argv[1:]
m = json.load(open(o + "/metrics.json")); r = json.load(open(o + "/run.json"))
t, z = m["temporal"], m["zeroshot"]
n = len(r["frames"])
# Frames between a frame's capture and its final label: a window online, the whole sequence offline.
latency = r["online"].get("latency_frames", r["online"]["window"]) if r.get("mode") == "online" else n
# Labels handed out over the sequence: online can issue more than K (at most K alive at a time), and
# the majority-vote mapping rewards more labels, so a gain is read next to this count.
ids = r["online"]["ids_issued"] if r.get("mode") == "online" else sum(1 for c in r.get("cluster_sizes", []) if c > 0)
print(json.dumps({"variant": v, "dataset": ds, "seed": int(s), "frames": n, "seconds": float(t1) - float(t0),
                  "miou": t["mIoU"], "zs_miou": z["mIoU"], "ose": t["OSE"], "use": t["USE"], "flicker": t["flicker"],
                  "latency": latency, "ids": ids, "rss_mib": r.get("peak_rss_mib", 0)}))
PY
      rm -rf "$o/labels" "$o/cache"
    done
  done
done
python3 "$root/bench/quality_table.py" "$results"
echo "(quality benchmark: $(( $(date +%s) - start )) s, backbone $BACKBONE, seeds $SEEDS)"
