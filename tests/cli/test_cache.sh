#!/usr/bin/env bash
# test_cache.sh — `jwm cache` end to end: a dataset written by h5py in the documented schema, byte-identical
# caches for 1 and 2 ranks and after an interrupted-then-resumed run, progress/summary output, and bad input
# (one-line error naming file and key, nonzero exit, no complete-looking output).
# Usage: bash test_cache.sh <path-to-jwm> <source-dir>
set -u
JWM=$1
SRC=$2
. "$SRC/tests/cli/cli_test_lib.sh" cache

# A small trajectory dataset written by h5py, following docs/data-formats.md.
$PY - "$T" <<'EOF' || { echo "FAIL: h5py could not write the dataset"; exit 1; }
import sys, h5py, numpy as np
d = sys.argv[1]
def write(path, actions_dtype=np.float32, complete=1):
    rng = np.random.default_rng(0)
    with h5py.File(path, "w") as f:
        a = f.attrs
        a["format_version"] = 1; a["complete"] = complete; a["env"] = "wall"; a["control_hz"] = 10.0
        a["provenance"] = "test_cache.sh"; a["n_episodes"] = 5
        a["action_dim"] = 2; a["proprio_dim"] = 2; a["state_dim"] = 2; a["height"] = 40; a["width"] = 40
        for i, T in enumerate([7, 4, 9, 3, 6]):
            g = f.create_group("episodes/%06d" % i)
            g.attrs["length"] = T
            fr = np.full((T, 40, 40, 3), 20, np.uint8)
            for t in range(T):
                y, x = (3 * t + 5 * i) % 32, (4 * t + i) % 32
                fr[t, y:y + 8, x:x + 8] = (230, 120, 40)
            g["frames"] = fr
            g["actions"] = rng.normal(size=(T, 2)).astype(actions_dtype)
            g["proprio"] = rng.normal(size=(T, 2)).astype(np.float32)
            g["state"] = rng.normal(size=(T, 2)).astype(np.float32)
write(d + "/traj.h5")
write(d + "/bad_dtype.h5", actions_dtype=np.float64)
write(d + "/incomplete.h5", complete=0)
EOF

# 1 rank, with the progress bar and summary on stderr.
if "$JWM" cache --data "$T/traj.h5" --out "$T/c1.h5" --dtype fp16 --compress 2 --batch 4 2> "$T/c1.err"; then
  ok "np 1 cache"
else
  fail "np 1 cache: $(cat "$T/c1.err")"
fi
grep -q "frames/s" "$T/c1.err" && grep -q "ETA" "$T/c1.err" || fail "no progress bar (frames/s, ETA) on stderr"
grep -q "bytes" "$T/c1.err" || fail "no summary of bytes written"
[ -e "$T/c1.h5.parts" ] && fail "parts directory left behind"

# 2 ranks: byte-identical file.
if mpirun --oversubscribe -n 2 "$JWM" cache --data "$T/traj.h5" --out "$T/c2.h5" --dtype fp16 --compress 2 --batch 4 \
     --quiet 2> "$T/c2.err"; then
  cmp -s "$T/c1.h5" "$T/c2.h5" && ok "np 2 cache is byte-identical to np 1" || fail "np 1 and np 2 caches differ"
else
  fail "np 2 cache: $(cat "$T/c2.err")"
fi

# Interrupted 2-rank run (one episode per rank), then resumed with the same settings.
if mpirun --oversubscribe -n 2 "$JWM" cache --data "$T/traj.h5" --out "$T/c3.h5" --dtype fp16 --compress 2 --batch 4 \
     --quiet --stop-after 1 2> "$T/c3a.err"; then
  fail "--stop-after run exited 0"
fi
[ -e "$T/c3.h5" ] && fail "interrupted run left a complete-looking $T/c3.h5"
n_parts=$(ls "$T/c3.h5.parts" | grep -c '^ep_.*\.h5$')
[ "$n_parts" = 2 ] || fail "expected 2 finished parts after the interruption, found $n_parts"
# Resuming with other settings is refused, naming what differs.
if "$JWM" cache --data "$T/traj.h5" --out "$T/c3.h5" --dtype bf16 --compress 2 --quiet 2> "$T/c3b.err"; then
  fail "resume with a different dtype was accepted"
else
  grep -q "dtype" "$T/c3b.err" || fail "dtype mismatch not named: $(cat "$T/c3b.err")"
fi
# Resumed on 1 rank: part files do not depend on the rank count that wrote them.
if JWM_CACHE_STOP_AFTER= "$JWM" cache --data "$T/traj.h5" --out "$T/c3.h5" --dtype fp16 \
     --compress 2 --batch 4 2> "$T/c3c.err"; then
  grep -q "resuming: 2 of 5" "$T/c3c.err" || fail "resumed run did not report skipping 2 episodes: $(cat "$T/c3c.err")"
  cmp -s "$T/c1.h5" "$T/c3.h5" && ok "resumed cache is byte-identical" || fail "resumed cache differs"
else
  fail "resume: $(cat "$T/c3c.err")"
fi

# The cache as h5py sees it.
$PY - "$T/c1.h5" <<'EOF' && ok "h5py reads the cache" || fail "h5py check of the cache"
import sys, h5py, numpy as np
f = h5py.File(sys.argv[1], "r")
assert f.attrs["complete"] == 1 and f.attrs["n_frames"] == 29
x = f["episodes/000002/features"]
assert x.dtype == np.float16 and x.shape[0] == 9 and x.shape[1] == f.attrs["n_tokens"], (x.dtype, x.shape)
assert np.isfinite(x[()]).all() and x[()].std() > 0
a = h5py.File(sys.argv[1].replace("c1.h5", "traj.h5"), "r")["episodes/000002/actions"][()]
assert (f["episodes/000002/actions"][()] == a).all()
EOF

# DROID pipeline end to end: tabletop recorded in the DROID raw layout → import-droid → cache.
if "$JWM" gen-data --env tabletop --format droid --out "$T/droid_raw" --episodes 1 --steps 12 --no-progress \
     2> "$T/gd.err" && "$JWM" import-droid --in "$T/droid_raw" --out "$T/droid.h5" --camera right --quiet 2> "$T/imp.err"; then
  $PY - "$T" <<'EOF2' && ok "import-droid of a tabletop DROID recording" || fail "import-droid contents"
import sys, glob, h5py, numpy as np
d = sys.argv[1]
f = h5py.File(d + "/droid.h5", "r")
assert f.attrs["env"] == "droid" and f.attrs["action_dim"] == 7 and f.attrs["n_episodes"] == 1
e = f["episodes/000000"]
raw = h5py.File(glob.glob(d + "/droid_raw/*/trajectory.h5")[0], "r")["observation/robot_state"]
cart, grip = raw["cartesian_position"][()], raw["gripper_position"][()].reshape(-1)
T = e.attrs["length"]
assert T == len(cart), (T, len(cart))  # recorded at 4 fps already: step 1
a, p = e["actions"][()], e["proprio"][()]
assert np.allclose(p[:, :6], cart, atol=1e-6) and np.allclose(p[:, 6], grip, atol=1e-6)
assert np.allclose(a[:-1, :3], np.diff(cart[:, :3], axis=0), atol=1e-6)
assert np.allclose(a[:-1, 6], np.diff(grip), atol=1e-6) and (a[-1] == 0).all()
EOF2
  "$JWM" cache --data "$T/droid.h5" --out "$T/droid_cache.h5" --quiet 2> "$T/dc.err" && ok "cache of the DROID import" \
    || fail "cache of the DROID import: $(cat "$T/dc.err")"
else
  fail "tabletop DROID recording / import: $(cat "$T/gd.err" "$T/imp.err" 2>/dev/null)"
fi

# Bad input: one line naming file and key, nonzero exit, no output file.
expect_error() {  # name, pattern..., -- command...
  local name=$1; shift
  local pats=()
  while [ "$1" != "--" ]; do pats+=("$1"); shift; done
  shift
  if "$@" > /dev/null 2> "$T/err"; then fail "$name: exited 0"; return; fi
  local lines
  lines=$(grep -c "jwm: error" "$T/err")
  [ "$lines" = 1 ] || fail "$name: expected one 'jwm: error' line, got: $(cat "$T/err")"
  for p in "${pats[@]}"; do grep -q -- "$p" "$T/err" || fail "$name: error lacks '$p': $(cat "$T/err")"; done
  ok "$name"
}
expect_error "missing dataset file" "$T/nope.h5" "not found" -- "$JWM" cache --data "$T/nope.h5" --out "$T/o1.h5" --quiet
expect_error "wrong dtype" "bad_dtype.h5" "/episodes/000000/actions" "expected float32, got float64" -- \
  "$JWM" cache --data "$T/bad_dtype.h5" --out "$T/o2.h5" --quiet
expect_error "incomplete dataset" "incomplete.h5" "complete" -- "$JWM" cache --data "$T/incomplete.h5" --out "$T/o3.h5" --quiet
expect_error "unknown encoder" "nosuch" -- "$JWM" cache --data "$T/traj.h5" --out "$T/o4.h5" --encoder nosuch --quiet
expect_error "bad dtype option" "fp8" -- "$JWM" cache --data "$T/traj.h5" --out "$T/o5.h5" --dtype fp8 --quiet
head -c 3000 "$T/traj.h5" > "$T/trunc.h5"
expect_error "truncated dataset" "trunc.h5" -- "$JWM" cache --data "$T/trunc.h5" --out "$T/o6.h5" --quiet
# --grid: the pyramid's token grid is recorded (16 tokens of 12 at grid 4); other encoders refuse it
if "$JWM" cache --data "$T/traj.h5" --out "$T/g4.h5" --grid 4 --quiet 2> "$T/g4.err" && $PY - "$T/g4.h5" <<'PY'
import h5py, sys
f = h5py.File(sys.argv[1], "r")
x = f["episodes/000000/features"]
assert f.attrs["n_tokens"] == 16 and x.shape[1:] == (16, 12), (f.attrs["n_tokens"], x.shape)
PY
then ok "cache --grid 4"; else fail "cache --grid 4: $(cat "$T/g4.err")"; fi
expect_error "grid for a fixed-grid encoder" "random_vit" "--grid 4" -- "$JWM" cache --data "$T/traj.h5" --out "$T/o10.h5" \
  --encoder random_vit --grid 4 --quiet
expect_error "negative grid" "grid" "-2" -- "$JWM" cache --data "$T/traj.h5" --out "$T/o11.h5" --grid -2 --quiet
expect_error "import-droid missing input" "$T/no_droid" -- "$JWM" import-droid --in "$T/no_droid" --out "$T/o7.h5" --quiet
# Inputs and outputs compared by file identity: "./", "..", a symlink and a hard link to the dataset are all
# refused and leave it byte-identical (before: the guard compared path strings and overwrote the dataset).
cp "$T/traj.h5" "$T/keep.h5"
mkdir -p "$T/sub"
ln -sf "$T/traj.h5" "$T/traj_link.h5"
ln -f "$T/traj.h5" "$T/traj_hard.h5"
for alias in "$T/./traj.h5" "$T/sub/../traj.h5" "$T/traj_link.h5" "$T/traj_hard.h5"; do
  expect_error "--out aliases --data ($alias)" "same file as --data" -- "$JWM" cache --data "$T/traj.h5" --out "$alias" --quiet
done
(cd "$T" && "$JWM" cache --data traj.h5 --out ./traj.h5 --quiet 2> "$T/err") && fail "cache --out ./traj.h5 succeeded"
cmp -s "$T/traj.h5" "$T/keep.h5" && ok "the dataset survived every alias" || fail "the dataset was modified through an alias"
rm -f "$T/traj_link.h5" "$T/traj_hard.h5"
# A FIFO as --data or --weights is refused at once instead of blocking forever.
mkfifo "$T/fifo"
expect_error "FIFO as --data" "FIFO" -- timeout 20 "$JWM" cache --data "$T/fifo" --out "$T/o8.h5" --quiet
expect_error "FIFO as --weights" "FIFO" -- timeout 20 "$JWM" cache --data "$T/traj.h5" --out "$T/o9.h5" \
  --encoder dinov2_vits14 --weights "$T/fifo" --quiet
for i in 1 2 3 4 5 6 7 8 9 10 11; do
  [ -e "$T/o$i.h5" ] && fail "bad input $i left $T/o$i.h5"
done

if [ $fails -ne 0 ]; then echo "$fails failure(s)"; exit 1; fi
echo "all passed"
