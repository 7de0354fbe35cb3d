# SIGINT during `segment` stops at the next safe point, says how to resume, exits 130, and
# --resume finishes the job from the cached windows.
source "$(dirname "$0")/lib.sh"
"$FS" demo -o "$TMP/d" --frames 24 --quiet --size 128 --region-size 16 >/dev/null || fail "demo for fixtures"
frames="$TMP/d/demo-input/frames"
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
