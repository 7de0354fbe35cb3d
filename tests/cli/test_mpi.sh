# `mpirun -np N frontier-seg segment ...`: the same labels as one process for every N (folder,
# bag, per-frame), resume with another N, and a failing or killed rank ending the whole job.
source "$(dirname "$0")/lib.sh"
source "$(dirname "$0")/mpi_lib.sh"
"$FS" demo -o "$TMP/d" --frames 30 --quiet >/dev/null || fail "demo frames"
frames="$TMP/d/demo-input/frames"

"$FS" segment "$frames" -o "$TMP/ref" "${P[@]}" || fail "single-process reference"
for n in 1 2 3; do
  if "${MPIRUN[@]}" -np $n "$FS" segment "$frames" -o "$TMP/o$n" "${P[@]}"; then
    same_labels "$TMP/o$n" "$TMP/ref" && pass "np $n: labels identical to the single process" || fail "np $n: labels differ"
    if [[ $n -gt 1 ]]; then
      $PY -c "
import json; r=json.load(open('$TMP/o$n/run.json')); m=r['mpi']
assert m['ranks']==$n and len(m['per_rank'])==$n, m
assert sum(p['frame_count'] for p in m['per_rank'])==30 and len(r['frames'])==30
assert [p['first_frame'] for p in m['per_rank']]==sorted(p['first_frame'] for p in m['per_rank'])
assert all(p['peak_rss_mib']>0 and p['timings_s']['total']>0 and p['first_frame']%4==0 for p in m['per_rank'])
# The per-frame work is split in contiguous blocks of frames, one per rank, of about equal size
# (the colour backbone's window clustering is cheap: no block moves by more than a window); windows
# that cross a block boundary get their last frames from the next rank.
b=[p['block_first_frame'] for p in m['per_rank']]+[30]
assert b[0]==0 and b==sorted(b) and all(abs(b[r]-30*r//$n)<=4 for r in range($n)), m
assert [p['first_frame'] for p in m['per_rank']]==[min((b[r]+3)//4*4, b[r+1]) for r in range($n)], m
assert sum(p['frames_handed_over'] for p in m['per_rank'])==sum(p['frames_received'] for p in m['per_rank'])>0, m
# Each rank paints an equal share of the frames whichever windows it owns; run.json lists them as one process does.
assert [p['frames_painted'] for p in m['per_rank']]==[30*(q+1)//$n-30*q//$n for q in range($n)], m
assert r['frames']==json.load(open('$TMP/ref/run.json'))['frames'], r['frames'][:2]" &&
        pass "np $n: run.json mpi block (ranks, per-rank frames and blocks, hand-over, painting, timings, peak memory)" || fail "np $n: run.json mpi block"
    fi
  else fail "mpirun -np $n"; fi
done
# More ranks than windows (3 windows of 12, 12 and 6 frames on 4 ranks): a rank with no window
# of its own still takes part in the pixel-weighted global stage (it once seeded unweighted there,
# and 5 ranks on 4 windows gave other labels than one process).
W12=(-q --size 128 --region-size 16 --window 12 --k-local 10 --k-global 6 --threads 1)
"$FS" segment "$frames" -o "$TMP/w12ref" "${W12[@]}" || fail "single-process reference, --window 12"
"${MPIRUN[@]}" -np 4 "$FS" segment "$frames" -o "$TMP/w12" "${W12[@]}" && same_labels "$TMP/w12" "$TMP/w12ref" &&
  $PY -c "import json; m=json.load(open('$TMP/w12/run.json'))['mpi']; assert any(p['frame_count']==0 for p in m['per_rank']), m" &&
  pass "np 4 on 3 windows (a rank owns none): labels identical" || fail "np 4 on 3 windows"
# Work stealing: whichever neighbour is slow (a test hook adds 150 ms to each frame of one rank),
# the other computes frames from the far end of its run; each frame is computed once and the
# labels stay those of one process.
for case in "2 0" "2 1" "3 1"; do
  read -r n slow <<<"$case"
  if FRONTIER_SEG_TEST_SLOW_RANK=$slow:150 "${MPIRUN[@]}" -x FRONTIER_SEG_TEST_SLOW_RANK -np $n "$FS" segment "$frames" -o "$TMP/st$n$slow" "${P[@]}" &&
     same_labels "$TMP/st$n$slow" "$TMP/ref" &&
     $PY -c "
import json; m=json.load(open('$TMP/st$n$slow/run.json'))['mpi']['per_rank']
taken=[p['frames_taken'] for p in m]; given=[p['frames_given'] for p in m]
assert sum(taken)==sum(given)>0 and given[$slow]>0 and taken[$slow]==0, (taken, given)
assert sum(p['frame_count'] for p in m)==30, m"; then
    pass "np $n, rank $slow slow: its neighbour took frames of its run, labels identical"
  else fail "np $n, rank $slow slow: work stealing"; fi
done
"$FS" segment "$frames" -o "$TMP/pf_ref" "${P[@]}" --per-frame || fail "per-frame reference"
"${MPIRUN[@]}" -np 2 "$FS" segment "$frames" -o "$TMP/pf2" "${P[@]}" --per-frame && same_labels "$TMP/pf2" "$TMP/pf_ref" &&
  pass "np 2 --per-frame identical" || fail "np 2 --per-frame"
# --skip-bad with a bad frame inside a block: the rank that skipped it fills its last window from
# the next block, whose rank decoded those frames as its own too; each good frame is still
# labelled and listed once (np 2/3/4, with and without overlays).
mkdir -p "$TMP/skipin" && cp "$frames"/*.png "$TMP/skipin"/ && head -c 100 "$frames/0011.png" >"$TMP/skipin/0011.png"
for n in 2 3 4; do
  for extra in "" "--overlay"; do
    o="$TMP/skip$n${extra:+ov}"
    if "${MPIRUN[@]}" -np $n "$FS" segment "$TMP/skipin" -o "$o" "${P[@]}" --skip-bad $extra 2>/dev/null && $PY -c "
import json, os; r=json.load(open('$o/run.json')); f=r['frames']
labels=[x['labels'] for x in f]; inputs=[os.path.basename(x['input']) for x in f]
assert len(f)==29 and len(set(labels))==29 and len(set(inputs))==29 and '0011.png' not in inputs, (len(f), inputs)
assert sorted(os.listdir('$o/labels'))==sorted(os.path.basename(l) for l in labels)
assert [os.path.basename(k) for k in r['skipped']]==['0011.png'] and sum(p['frame_count'] for p in r['mpi']['per_rank'])==29"; then
      pass "np $n --skip-bad${extra:+ $extra}: a bad frame in a block, every good frame labelled and listed once"
    else fail "np $n --skip-bad${extra:+ $extra}: frames listed twice or missing"; fi
  done
done
"${MPIRUN[@]}" -np 2 "$FS" segment "$frames" -o "$TMP/ov2" "${P[@]}" --overlay --video "$TMP/ov2/v.mp4" &&
  [[ $(ls "$TMP/ov2/overlay" | wc -l) == 30 && -s "$TMP/ov2/v.rank0.mp4" && -s "$TMP/ov2/v.rank1.mp4" ]] &&
  pass "np 2: every overlay, one video per rank" || fail "np 2 overlays/videos"

# A bag: each rank skips to its own messages.
bash "$SRC/tests/fixtures/bags/make_all.sh" "$TMP/fx" >/dev/null || fail "bag fixtures"
"$FS" segment "$TMP/fx/ros1_lz4.bag" --topic /camera/image_raw -o "$TMP/bag1" "${P[@]}" || fail "bag reference"
"${MPIRUN[@]}" -np 3 "$FS" segment "$TMP/fx/ros1_lz4.bag" --topic /camera/image_raw -o "$TMP/bag3" "${P[@]}" &&
  same_labels "$TMP/bag3" "$TMP/bag1" && pass "np 3 on a ROS 1 bag identical" || fail "np 3 on a bag"
# Indexed bags are read by index: a rank starts at its block and a neighbour takes frames from
# the far end of a slow rank's run, as in a folder; labels, stamps and overlays as one process.
for bag in chunked.mcap ros1_lz4.bag humble.db3; do
  "$FS" segment "$TMP/fx/$bag" --topic /camera/image_raw -o "$TMP/bs1_$bag" "${P[@]}" || fail "$bag reference"
  if FRONTIER_SEG_TEST_SLOW_RANK=1:150 "${MPIRUN[@]}" -x FRONTIER_SEG_TEST_SLOW_RANK -np 2 "$FS" segment "$TMP/fx/$bag" \
       --topic /camera/image_raw -o "$TMP/bs2_$bag" "${P[@]}" --overlay &&
     same_labels "$TMP/bs2_$bag" "$TMP/bs1_$bag" && [[ $(ls "$TMP/bs2_$bag/overlay" | wc -l) == 16 ]] &&
     $PY -c "
import json; a=json.load(open('$TMP/bs2_$bag/run.json')); b=json.load(open('$TMP/bs1_$bag/run.json'))
m=a['mpi']['per_rank']; taken=[p['frames_taken'] for p in m]; given=[p['frames_given'] for p in m]
assert sum(taken)==sum(given)>0 and given[1]>0, (taken, given)
key=lambda f: (f['index'], f['stamp_ns'], f['message_index'], f['labels'])
assert [key(f) for f in a['frames']]==[key(f) for f in b['frames']]"; then
    pass "np 2 on $bag, rank 1 slow: frames taken by index, labels, stamps and overlays as one process"
  else fail "np 2 on $bag with a slow rank"; fi
done

# Resume with another rank count: the windows cached by 3 ranks, finished by 2.
"${MPIRUN[@]}" -np 3 "$FS" segment "$frames" -o "$TMP/rs" "${P[@]}" --keep-cache || fail "np 3 --keep-cache"
rm -rf "$TMP/rs/labels" "$TMP/rs/run.json"
"${MPIRUN[@]}" -np 2 "$FS" segment "$frames" -o "$TMP/rs" "${P[@]}" --resume && same_labels "$TMP/rs" "$TMP/ref" &&
  $PY -c "import json; m=json.load(open('$TMP/rs/run.json'))['mpi']; assert sum(p['resumed_windows'] for p in m['per_rank'])==8, m" &&
  pass "cache of 3 ranks resumed by 2: all 8 windows reused, labels identical" || fail "resume with another N"

# A bad frame in rank 1's block: the job stops, naming the rank that read it (rank 1, or rank 0
# where it took the far end of rank 1's run) and the file; --resume finishes it.
mkdir -p "$TMP/bad" && cp "$frames"/*.png "$TMP/bad/"
cp "$TMP/bad/0029.png" "$TMP/good29.png" && echo broken > "$TMP/bad/0029.png"
err=$("${MPIRUN[@]}" -np 2 "$FS" segment "$TMP/bad" -o "$TMP/fault" "${P[@]}" 2>&1 >/dev/null); rc=$?
if [[ $rc -ne 0 && $rc -ne 124 ]] && grep -Eq "rank [01]: .*0029.png" <<<"$err"; then pass "failing rank: job stopped (exit $rc), message names the rank and the frame"
else fail "failing rank: exit $rc, $err"; fi
[[ ! -e "$TMP/fault/run.json" ]] && pass "no run.json after the failure" || fail "run.json after a failed job"
cp "$TMP/good29.png" "$TMP/bad/0029.png"
"${MPIRUN[@]}" -np 3 "$FS" segment "$TMP/bad" -o "$TMP/fault" "${P[@]}" --resume && same_labels "$TMP/fault" "$TMP/ref" &&
  $PY -c "import json; m=json.load(open('$TMP/fault/run.json'))['mpi']; assert sum(p['resumed_windows'] for p in m['per_rank'])>0, m" &&
  pass "fixed frame, --resume with 3 ranks reuses the cached windows: labels identical" || fail "resume after the failure"

# A killed rank: mpirun ends the job (no hang). The frames are large so that the job is still
# running when the kill comes (at 256 x 256 it took ~1.05 s, and sometimes ended first).
"${MPIRUN[@]}" -np 2 "$FS" segment "$frames" -o "$TMP/kill" -q --size 1024 --region-size 48 --window 4 --threads 1 --k-local 40 >/dev/null 2>&1 &
mp=$!
for _ in $(seq 100); do [[ $(pgrep -f -c "frontier-seg segment $frames -o $TMP/kill") -ge 2 ]] && break; sleep 0.1; done
sleep 1
pkill -9 -n -f "frontier-seg segment $frames -o $TMP/kill"
wait $mp; rc=$?
[[ $rc -ne 0 && $rc -ne 124 ]] && pass "killed rank: mpirun ended the job (exit $rc)" || fail "killed rank: exit $rc"
finish
