# SIGINT during `segment` stops at the next safe point, says how to resume, exits 130, and
# --resume finishes the job from the cached windows; SIGINT ends a `stream` with its output finished.
source "$(dirname "$0")/lib.sh"
"$FS" demo -o "$TMP/d" --frames 24 --quiet --size 128 --region-size 16 >/dev/null || fail "demo for fixtures"
frames="$TMP/d/demo-input/frames"

# `stream` stopped by SIGINT (how a live run ends): exit 130, and what it wrote is a finished
# output — run.json listing exactly the frames whose labels exist, readable by eval's reader.
mkdir -p "$TMP/long"  # the 24 demo frames 17 times over: a stream long enough to be stopped
i=0
for _ in $(seq 1 17); do
  for f in "$frames"/*; do ln "$f" "$TMP/long/$(printf '%04d' $i).${f##*.}"; i=$((i + 1)); done
done
"$FS" stream "$TMP/long" -o "$TMP/live" --size 128 --region-size 16 --window 4 --k-local 10 --k-global 6 \
  --threads 2 2> "$TMP/serr" > /dev/null &
spid=$!
for _ in $(seq 1 600); do [[ $(ls "$TMP/live/labels" 2>/dev/null | wc -l) -ge 12 ]] && break; sleep 0.02; done
kill -INT $spid
wait $spid
rc=$?
if [[ $rc -eq 130 ]]; then
  pass "stream: SIGINT -> exit 130"
  grep -q "run.json lists the" "$TMP/serr" && pass "stream: message says what run.json holds" || fail "stream message: $(cat "$TMP/serr")"
  /usr/bin/python3 - "$TMP/live" <<'PY' && pass "stream: run.json lists every labelled frame, marked interrupted" || fail "stream: run.json after SIGINT"
import json, os, sys
o = sys.argv[1]
r = json.load(open(o + "/run.json"))
labels = sorted(os.listdir(o + "/labels"))
listed = sorted(os.path.basename(f["labels"]) for f in r["frames"])
assert r["interrupted"] is True and r["mode"] == "online", r.get("interrupted")
assert listed == labels and len(labels) >= 12, (len(listed), len(labels))
assert [f["index"] for f in r["frames"]] == list(range(len(labels)))
assert r["frames_without_labels"] >= 0
PY
  no_temp_files "$TMP/live"
  [[ ! -e "$TMP/live/cache" ]] && pass "stream: no cache left" || fail "stream: cache left after SIGINT"
elif [[ $rc -eq 0 ]]; then
  echo "note: the stream finished before the signal arrived"
else
  fail "stream: SIGINT -> exit $rc: $(cat "$TMP/serr")"
fi

args=(segment "$frames" -o "$TMP/out" --window 4 --k-local 20 --k-global 8 --threads 2)
"$FS" "${args[@]}" 2> "$TMP/err" &
pid=$!
for _ in $(seq 1 600); do [[ -e "$TMP/out/cache/windows/window_000001.bin" ]] && break; sleep 0.05; done
kill -INT $pid
wait $pid
rc=$?
if [[ $rc -eq 130 ]]; then pass "SIGINT -> exit 130"; elif [[ $rc -eq 0 ]]; then
  echo "note: the run finished before the signal arrived; nothing to resume"; finish; exit 0
else fail "SIGINT -> exit $rc: $(cat "$TMP/err")"; fi
grep -q -- "--resume" "$TMP/err" && pass "message says how to resume" || fail "no resume hint: $(cat "$TMP/err")"
[[ ! -e "$TMP/out/run.json" ]] && pass "no run.json from the interrupted run" || fail "run.json written by an interrupted run"
if "$FS" "${args[@]}" --resume 2> "$TMP/err2"; then pass "--resume finished"; else fail "--resume failed: $(cat "$TMP/err2")"; fi
grep -q "resumed" "$TMP/err2" && pass "cached windows were reused" || fail "nothing was resumed: $(cat "$TMP/err2")"
n=$(ls "$TMP/out/labels" | wc -l)
[[ $n -eq 24 ]] && pass "24 label files" || fail "$n label files, expected 24"
no_temp_files "$TMP/out"
finish
