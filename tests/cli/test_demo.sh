# `frontier-seg demo` renders, segments and scores the synthetic video end to end.
source "$(dirname "$0")/lib.sh"
out="$TMP/demo"
if "$FS" demo -o "$out" --frames 12 --quiet > "$TMP/stdout"; then pass "demo ran"; else fail "demo exit code $?"; fi
grep -q "mIoU" "$TMP/stdout" && pass "metrics printed" || fail "no metrics table on stdout"
for f in run.json metrics.json confusion.csv confusion.png labels/0000.png overlay/0011.jpg; do
  [[ -s "$out/$f" ]] && pass "$f written" || fail "$f missing"
done
miou=$(python3 -c "import json,sys; print(json.load(open(sys.argv[1]))['temporal']['mIoU'])" "$out/metrics.json")
python3 -c "import sys; sys.exit(0 if float(sys.argv[1]) > 60 else 1)" "$miou" && pass "demo mIoU $miou > 60" || fail "demo mIoU $miou too low"
no_temp_files "$out"
finish
