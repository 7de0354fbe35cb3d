#!/usr/bin/env bash
# A dataset of many sequences as a Slurm job array: one sequence per array task.
#   SEQUENCES=sequences.txt OUT=/shared/out sbatch --array=0-$(( $(wc -l < sequences.txt) - 1 ))%16 scripts/slurm_array.sh
# sequences.txt lists one INPUT per line (a folder of frames, a list file, a video or a bag;
# FS_ARGS adds options, e.g. FS_ARGS="--backbone mobilenetv2 --weights mnv2.safetensors --topic /cam/image_raw").
# Each task writes OUT/<sequence name>/; a task that was preempted or timed out resumes from its
# cached windows when the array task runs again. For one very long sequence, use MPI instead:
#   srun --mpi=pmix -n 16 frontier-seg segment drive.bag -o OUT/drive ...
# Outside Slurm (a test, a workstation): SLURM_ARRAY_TASK_ID=3 bash scripts/slurm_array.sh
#SBATCH --job-name=frontier-seg
#SBATCH --cpus-per-task=2
#SBATCH --mem=8G
#SBATCH --time=04:00:00
#SBATCH --output=frontier-seg-%A_%a.log
set -euo pipefail
list=${SEQUENCES:?set SEQUENCES to a file listing one sequence per line}
out=${OUT:-out}
task=${SLURM_ARRAY_TASK_ID:?not an array task: set SLURM_ARRAY_TASK_ID}
fs=${FRONTIER_SEG:-frontier-seg}
seq=$(grep -v '^[[:space:]]*\(#\|$\)' "$list" | sed -n "$((task + 1))p")
[[ -n "$seq" ]] || { echo "task $task: $list has no sequence $task" >&2; exit 1; }
name=$(basename "${seq%/}")
name=${name%.*}
resume=()
[[ -e "$out/$name/cache/manifest.json" && ! -e "$out/$name/run.json" ]] && resume=(--resume)
# shellcheck disable=SC2086  # FS_ARGS is a list of options
exec "$fs" segment "$seq" -o "$out/$name" --threads "${SLURM_CPUS_PER_TASK:-0}" -q "${resume[@]}" ${FS_ARGS:-}
