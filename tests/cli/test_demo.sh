# `frontier-seg demo` renders, segments and scores the synthetic video end to end.
source "$(dirname "$0")/lib.sh"
out="$TMP/demo"
if "$FS" demo -o "$out" --frames 12 --quiet > "$TMP/stdout"; then pass "demo ran"; else fail "demo exit code $?"; fi
grep -q "mIoU" "$TMP/stdout" && pass "metrics printed" || fail "no metrics table on stdout"
for f in run.json metrics.json confusion.csv confusion.png labels/0000.png overlay/0011.jpg report.html report/0_overlay.jpg; do
  [[ -s "$out/$f" ]] && pass "$f written" || fail "$f missing"
done
miou=$(python3 -c "import json,sys; print(json.load(open(sys.argv[1]))['temporal']['mIoU'])" "$out/metrics.json")
python3 -c "import sys; sys.exit(0 if float(sys.argv[1]) > 60 else 1)" "$miou" && pass "demo mIoU $miou > 60" || fail "demo mIoU $miou too low"
# run.json records the run's own peak memory (Linux VmHWM): a plausible size, not the test shell's.
python3 -c "import json,sys; m=json.load(open(sys.argv[1]))['peak_rss_mib']; sys.exit(0 if 10 < m < 4096 else 1)" "$out/run.json" \
  && pass "run.json peak_rss_mib plausible" || fail "run.json peak_rss_mib missing or implausible"
# `report` redoes the evaluation recorded in metrics.json and rewrites the HTML.
rm -f "$out/report.html"
if "$FS" report "$out" > /dev/null; then pass "report ran"; else fail "report exit code $?"; fi
grep -q '<img id=confusion' "$out/report.html" && [[ $(grep -o '<img src="report/' "$out/report.html" | wc -l) -ge 8 ]] \
  && pass "report.html has the frame strip and the confusion image" || fail "report.html incomplete"
v=$("$FS" --version)
[[ "$(head -1 <<< "$v")" =~ ^frontier-seg\ [0-9]+\.[0-9]+\.[0-9]+$ ]] && pass "--version prints the version first" || fail "--version: $v"
grep -q "^backbones: oneDNN ISA [a-z0-9_]*, bf16 " <<< "$v" && grep -q "^threads: --threads 0 uses [0-9]* CPU" <<< "$v" \
  && pass "--version says what this machine gives: $(tail -n +2 <<< "$v" | tr '\n' ';')" || fail "--version: $v"
# libgomp reads OMP_WAIT_POLICY when it loads: the tool's default (passive) must be in place by
# then, and a policy the user set must win. libgomp displays an unset policy as PASSIVE too, so
# what is checked is its effect: no spinning before a waiting thread sleeps (GOMP_SPINCOUNT 0).
env -u OMP_WAIT_POLICY -u GOMP_SPINCOUNT OMP_DISPLAY_ENV=verbose "$FS" --help 2>&1 | grep -q "GOMP_SPINCOUNT = '0'" \
  && pass "OpenMP waits passively by default" || fail "OpenMP spins before it waits (GOMP_SPINCOUNT is not 0)"
OMP_WAIT_POLICY=active OMP_DISPLAY_ENV=verbose "$FS" --help 2>&1 | grep -q "OMP_WAIT_POLICY = 'ACTIVE'" \
  && pass "the user's OMP_WAIT_POLICY wins" || fail "the user's OMP_WAIT_POLICY was overridden"
env -u OMP_WAIT_POLICY GOMP_SPINCOUNT=1000 OMP_DISPLAY_ENV=verbose "$FS" --help 2>&1 | grep -q "GOMP_SPINCOUNT = '1000'" \
  && pass "the user's GOMP_SPINCOUNT wins" || fail "the user's GOMP_SPINCOUNT was overridden"
# OMP_DYNAMIC=true would let OpenMP hand out smaller teams than oneDNN planned for (wrong k-means
# distances on a loaded machine): the tool turns it off, so the labels are the same with it set.
frames="$out/demo-input/frames"
"$FS" segment "$frames" -o "$TMP/dyn0" -q --size 128 --region-size 16 --threads 2 || fail "segment for the OMP_DYNAMIC reference"
OMP_DYNAMIC=true "$FS" segment "$frames" -o "$TMP/dyn1" -q --size 128 --region-size 16 --threads 2 &&
  cmp -s <(cd "$TMP/dyn0/labels" && cat *) <(cd "$TMP/dyn1/labels" && cat *) &&
  pass "OMP_DYNAMIC=true: the same labels" || fail "OMP_DYNAMIC=true changed the labels"
# Labels are painted and written on every thread: one thread and five (more than the CPUs) give
# the same label files and the same frame list in run.json, in frame order.
"$FS" segment "$frames" -o "$TMP/paint1" -q --size 128 --region-size 16 --threads 1 || fail "segment --threads 1"
"$FS" segment "$frames" -o "$TMP/paint5" -q --size 128 --region-size 16 --threads 5 || fail "segment --threads 5"
frame_list() { python3 -c "import json,sys; print(json.dumps(json.load(open(sys.argv[1]))['frames']))" "$1/run.json"; }
cmp -s <(cd "$TMP/paint1/labels" && ls && cat *) <(cd "$TMP/paint5/labels" && ls && cat *) &&
  [[ "$(frame_list "$TMP/paint1")" == "$(frame_list "$TMP/paint5")" ]] &&
  pass "labels painted on 5 threads: the files and run.json's frame list of 1 thread" || fail "painting on 5 threads changed the labels or the frame list"
# Pinned to one CPU (taskset, a container's cpuset): --threads 0 means the CPUs it may use, not the
# machine's, and nothing is printed (Debian's OpenCV runs on TBB, which warned for every worker).
if command -v taskset > /dev/null; then
  taskset -c "$(taskset -pc $$ | sed 's/.*: *//; s/[,-].*//')" "$FS" segment "$frames" -o "$TMP/pinned" -q --size 128 --region-size 16 \
    > "$TMP/pinned.out" 2>&1 || fail "segment pinned to one CPU: $(cat "$TMP/pinned.out")"
  [[ ! -s "$TMP/pinned.out" ]] && pass "pinned to one CPU: nothing printed" || fail "pinned to one CPU printed: $(cat "$TMP/pinned.out")"
  t=$(python3 -c "import json,sys; print(json.load(open(sys.argv[1]))['threads_used'])" "$TMP/pinned/run.json")
  [[ $t == 1 ]] && pass "pinned to one CPU: 1 thread" || fail "pinned to one CPU: $t threads"
  cmp -s <(cd "$TMP/dyn0/labels" && cat *) <(cd "$TMP/pinned/labels" && cat *) && pass "pinned: the same labels" || fail "pinned: other labels"
  taskset -c "$(taskset -pc $$ | sed 's/.*: *//; s/[,-].*//')" "$FS" --version | grep -q "uses 1 CPU (of" \
    && pass "pinned: --version says 1 CPU" || fail "pinned --version: $(taskset -c 0 "$FS" --version)"
else
  echo "skipped: taskset not found (util-linux)"
fi
no_temp_files "$out"
# A second run into the same folder replaces the first: the demo's 12 labels, its overlays and its
# evaluation go (a file of the user's own in labels/ stays, with a warning), so the folder never
# mixes two runs and no metrics outlive the labels they scored.
touch "$out/labels/mine.png"
ls "$frames"/*.png | sort | head -3 > "$TMP/three.txt"
"$FS" segment "$TMP/three.txt" -o "$out" -q --size 128 --region-size 16 2> "$TMP/again.err" || fail "segment into the demo's folder: $(cat "$TMP/again.err")"
n_lab=$(ls "$out/labels" | wc -l); n_ov=$(ls "$out/overlay" 2>/dev/null | wc -l)
[[ $n_lab == 4 && $n_ov == 0 && ! -e "$out/metrics.json" && ! -e "$out/report.html" && ! -e "$out/confusion.csv" && ! -e "$out/report" && -e "$out/labels/mine.png" ]] \
  && pass "a second run replaced the first's outputs (3 labels + the user's file, no overlays, no metrics)" \
  || fail "a second run left the first's outputs: $n_lab labels, $n_ov overlays, $(ls "$out" | tr '\n' ' ')"
grep -q "labels holds 1 file this run did not write" "$TMP/again.err" && pass "the user's file in labels/ is named in a warning" \
  || fail "no warning for the user's file: $(cat "$TMP/again.err")"
expect_fail 3 "metrics.json" -- "$FS" report "$out"
python3 -c "import json,sys; sys.exit(0 if len(json.load(open(sys.argv[1]))['frames']) == 3 else 1)" "$out/run.json" \
  && pass "run.json lists the second run's 3 frames" || fail "run.json after the second run"
finish
