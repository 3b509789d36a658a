#!/usr/bin/env bash
# test_gen_data.sh — `jwm gen-data` end to end: np=1 and np=2 give identical datasets (compared dataset
# by dataset with h5py; HDF5 object timestamps may differ), a progress bar on stderr, and bad input fails
# with one line, a non-zero exit and no output file.
# Usage: bash test_gen_data.sh <path-to-jwm> <source-dir>
set -u
JWM=$1
SRC=$2
. "$SRC/tests/cli/cli_test_lib.sh" gen_data
fail() { echo "FAIL: $*"; exit 1; }  # this test stops at the first failure

"$JWM" gen-data --env wall --out "$T/np1.h5" --episodes 7 --steps 6 --seed 3 --render-size 20 2> "$T/progress.txt" \
  || fail "np=1 gen-data failed: $(cat "$T/progress.txt")"
grep -q "7/7 episodes" "$T/progress.txt" || fail "no progress bar on stderr: $(cat "$T/progress.txt")"
grep -q "ep/s" "$T/progress.txt" || fail "progress bar has no rate"
[ -f "$T/np1.h5.partial" ] && fail "partial file left behind"

# The np=1 = np=2 and seed checks are the point of this test: without mpirun it fails (tests/cli/cli_test_lib.sh).
need_mpirun
mpirun --oversubscribe -n 2 "$JWM" gen-data --env wall --out "$T/np2.h5" --episodes 7 --steps 6 --seed 3 \
  --render-size 20 --no-progress > "$T/mpi.txt" 2>&1 || fail "np=2 gen-data failed: $(cat "$T/mpi.txt")"
"$JWM" gen-data --env wall --out "$T/other_seed.h5" --episodes 7 --steps 6 --seed 4 --render-size 20 --no-progress \
  || fail "seed 4 run failed"
"$PY" - "$T/np1.h5" "$T/np2.h5" "$T/other_seed.h5" <<'PYEOF' || fail "datasets differ"
import sys, h5py, numpy as np
a, b, c = (h5py.File(p, "r") for p in sys.argv[1:4])
assert dict(a.attrs) == dict(b.attrs), (dict(a.attrs), dict(b.attrs))
assert a.attrs["complete"] == 1 and a.attrs["n_episodes"] == 7
names = sorted(a["episodes"].keys())
assert names == sorted(b["episodes"].keys()) and len(names) == 7, names
for n in names:
    for k in ("frames", "actions", "proprio", "state"):
        x, y = a["episodes"][n][k][()], b["episodes"][n][k][()]
        assert x.shape == y.shape and x.dtype == y.dtype and np.array_equal(x, y), (n, k)
assert a["episodes/000000/frames"].shape == (6, 20, 20, 3)
# a different seed must change the data (the comparison above is not vacuous)
assert not np.array_equal(a["episodes/000000/state"][()], c["episodes/000000/state"][()])
print("np=1 and np=2 datasets identical:", len(names), "episodes")
PYEOF
# PointMaze renders through OSMesa; under MPI each rank uses fewer Mesa threads — the pixels must not change.
"$JWM" gen-data --env pointmaze --out "$T/pm1.h5" --episodes 3 --steps 4 --seed 2 --render-size 32 --no-progress \
  || fail "pointmaze np=1 failed"
mpirun --oversubscribe -n 2 "$JWM" gen-data --env pointmaze --out "$T/pm2.h5" --episodes 3 --steps 4 --seed 2 \
  --render-size 32 --no-progress > "$T/mpi2.txt" 2>&1 || fail "pointmaze np=2 failed: $(cat "$T/mpi2.txt")"
"$PY" - "$T/pm1.h5" "$T/pm2.h5" <<'PYEOF' || fail "pointmaze datasets differ between np=1 and np=2"
import sys, h5py, numpy as np
a, b = (h5py.File(p, "r") for p in sys.argv[1:3])
for n in a["episodes"]:
    for k in ("frames", "actions", "proprio", "state"):
        assert np.array_equal(a["episodes"][n][k][()], b["episodes"][n][k][()]), (n, k)
assert a["episodes/000002/frames"][()].std() > 0
PYEOF

# Bad input: unknown env, zero episodes, bad render size.
for args in "--env nope" "--env wall --episodes 0" "--env wall --render-size 0 --episodes 2"; do
  # shellcheck disable=SC2086
  if "$JWM" gen-data $args --out "$T/bad.h5" --no-progress > "$T/out.txt" 2> "$T/err.txt"; then
    fail "gen-data $args succeeded"
  fi
  [ "$(wc -l < "$T/err.txt")" -eq 1 ] || fail "gen-data $args: expected a one-line error, got: $(cat "$T/err.txt")"
  [ -e "$T/bad.h5" ] && fail "gen-data $args left $T/bad.h5"
  [ -e "$T/bad.h5.partial" ] && fail "gen-data $args left a .partial"
done
grep -q "nope" <("$JWM" gen-data --env nope --out "$T/bad.h5" 2>&1) || fail "error does not name the bad env"
echo "PASS"
