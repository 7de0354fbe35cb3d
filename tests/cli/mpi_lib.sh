# Shared by the MPI CLI tests (source after lib.sh): the launcher, small pipeline settings and
# same_labels OUT_A OUT_B (same frames, indices and label pixels).
PY=/usr/bin/python3
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 OMPI_MCA_rmaps_base_oversubscribe=1
# In the sanitizer run: AddressSanitizer still checks every access, but leak checking is off for
# the MPI processes. OpenMPI's and PMIx's plug-ins keep lifetime allocations and are unloaded
# before LeakSanitizer reports, so it cannot name (or suppress) them; our code paths are the
# single-process ones the rest of the suite leak-checks.
export ASAN_OPTIONS="${ASAN_OPTIONS:+$ASAN_OPTIONS:}detect_leaks=0"
command -v mpirun >/dev/null || { fail "mpirun not found (scripts/setup.sh installs openmpi-bin)"; finish; }
ldd "$FS" | grep -q libmpi || ldd "$(dirname "$FS")/libfrontier_seg.so.0" 2>/dev/null | grep -q libmpi ||
  { fail "frontier-seg was built without MPI (libopenmpi-dev missing at configure time)"; finish; }
MPIRUN=(timeout 300 mpirun --oversubscribe)
P=(-q --size 128 --region-size 16 --window 4 --k-local 10 --k-global 6 --threads 1)

same_labels() {
  $PY - "$1" "$2" <<'PYEOF'
import json, os, sys
import numpy as np
from PIL import Image
def load(d):
    r = json.load(open(d + "/run.json"))
    return [(f["index"], os.path.basename(f["input"]), np.array(Image.open(d + "/" + f["labels"]))) for f in r["frames"]]
a, b = load(sys.argv[1]), load(sys.argv[2])
sys.exit(0 if len(a) == len(b) > 0 and all(x[0] == y[0] and x[1] == y[1] and (x[2] == y[2]).all() for x, y in zip(a, b)) else 1)
PYEOF
}
