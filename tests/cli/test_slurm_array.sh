# scripts/slurm_array.sh, run as Slurm would (one array task per sequence), outside Slurm.
source "$(dirname "$0")/lib.sh"
"$FS" demo -o "$TMP/a" --frames 6 --quiet >/dev/null || fail "demo a"
"$FS" demo -o "$TMP/b" --frames 5 --quiet >/dev/null || fail "demo b"
mv "$TMP/a/demo-input/frames" "$TMP/seqA" && mv "$TMP/b/demo-input/frames" "$TMP/seqB"
printf '# two sequences\n%s\n\n%s\n' "$TMP/seqA" "$TMP/seqB" > "$TMP/seqs.txt"
for t in 0 1; do
  SEQUENCES="$TMP/seqs.txt" OUT="$TMP/out" FRONTIER_SEG="$FS" SLURM_ARRAY_TASK_ID=$t SLURM_CPUS_PER_TASK=1 \
    FS_ARGS="--size 128 --region-size 16 --k-local 8 --k-global 4" bash "$SRC/scripts/slurm_array.sh" || fail "array task $t"
done
n_a=$(/usr/bin/python3 -c "import json; print(len(json.load(open('$TMP/out/seqA/run.json'))['frames']))" 2>/dev/null)
n_b=$(/usr/bin/python3 -c "import json; print(len(json.load(open('$TMP/out/seqB/run.json'))['frames']))" 2>/dev/null)
[[ "$n_a" == 6 && "$n_b" == 5 ]] && pass "one sequence per array task: seqA 6 frames, seqB 5 frames" || fail "array outputs: $n_a $n_b"
SEQUENCES="$TMP/seqs.txt" OUT="$TMP/out" FRONTIER_SEG="$FS" SLURM_ARRAY_TASK_ID=2 bash "$SRC/scripts/slurm_array.sh" 2>/dev/null &&
  fail "task beyond the list succeeded" || pass "a task beyond the list fails clearly"
finish
