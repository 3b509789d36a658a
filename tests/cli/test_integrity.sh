#!/usr/bin/env bash
# test_integrity.sh — corruption is an error naming the dataset, not a "complete" cache of garbage:
# 16-byte flips at 40 places inside the data regions of a jwm-written Wall dataset (Fletcher-32 on every
# chunked dataset), NaN/Inf planted in a cache's features (finiteness check on training reads, naming the
# episode), files without checksums announced as such, and a crafted episode count refused before allocating.
# Usage: bash test_integrity.sh <path-to-jwm> <source-dir>
set -u
JWM=$1
SRC=$2
. "$SRC/tests/cli/cli_test_lib.sh" integrity
$PY -c "import h5py, numpy" || { echo "FAIL: python3 h5py/numpy missing (apt-get install python3-h5py)"; exit 1; }

"$JWM" gen-data --env wall --episodes 4 --steps 12 --out "$T/w.h5" --no-progress 2> /dev/null || { echo "FAIL: gen-data"; exit 1; }
$PY - "$T/w.h5" <<'EOF2' || fail "the datasets jwm writes carry no Fletcher-32 filter"
import sys, h5py
with h5py.File(sys.argv[1], "r") as f:
    for k in ("frames", "actions", "proprio", "state"):
        d = f["episodes/000000/" + k]
        assert d.fletcher32, k
EOF2

# Byte offsets inside the stored chunks (data regions, not metadata) of every episode's frames.
$PY - "$T/w.h5" > "$T/offsets" <<'EOF2'
import sys, h5py, numpy as np
offs = []
with h5py.File(sys.argv[1], "r") as f:
    for e in sorted(f["episodes"]):
        d = f["episodes"][e]["frames"]
        for i in range(d.id.get_num_chunks()):
            c = d.id.get_chunk_info(i)
            offs += [c.byte_offset + j * (c.size // 11) for j in range(1, 11)]
rng = np.random.default_rng(1)
for o in rng.choice(offs, size=min(40, len(offs)), replace=False): print(int(o))
EOF2
[ "$(wc -l < "$T/offsets")" -ge 10 ] || fail "found only $(wc -l < "$T/offsets") data offsets"
accepted=0; n=0
while read -r off; do
  n=$((n + 1))
  cp "$T/w.h5" "$T/flip.h5"
  $PY -c "
import sys; p, o = sys.argv[1], int(sys.argv[2])
b = bytearray(open(p, 'rb').read()); b[o:o+16] = bytes(x ^ 0xA5 for x in b[o:o+16]); open(p, 'wb').write(b)" "$T/flip.h5" "$off"
  rm -f "$T/fc.h5"
  if "$JWM" cache --data "$T/flip.h5" --out "$T/fc.h5" --quiet 2> "$T/flip.err"; then
    accepted=$((accepted + 1))
  else
    grep -q "jwm: error.*episodes/[0-9]*/frames" "$T/flip.err" || fail "flip at $off: error does not name the dataset: $(cat "$T/flip.err")"
    [ -e "$T/fc.h5" ] && fail "flip at $off: a cache was written"
  fi
done < "$T/offsets"
[ $accepted = 0 ] && ok "all $n byte flips refused, naming the dataset" || fail "$accepted of $n corrupted datasets were accepted"

# NaN in a cache's features: the training reader (bench loader --cache reads through it) refuses, naming the episode.
"$JWM" cache --data "$T/w.h5" --out "$T/c.h5" --quiet 2> /dev/null || fail "cache"
cp "$T/c.h5" "$T/nan.h5"
$PY - "$T/nan.h5" <<'EOF2'
import sys, h5py, numpy as np
with h5py.File(sys.argv[1], "r+") as f:
    d = f["episodes/000002/features"]
    v = d[...]; v[:, 0, 7] = np.nan; d[...] = v  # every frame of episode 2: any slice of it hits one
EOF2
# Changed after jwm sealed it: refused as damaged before HDF5 reads it (data/hdf5_util.h file_seal).
"$JWM" bench loader --cache "$T/nan.h5" --batches 5 --batch 2 --frames 2 --tokens 4 --width 8 --episodes 2 \
    --episode-len 12 --json > /dev/null 2> "$T/sealed.err" && fail "a cache changed after sealing was read"
grep -q "nan.h5: damaged: its content does not match the digest jwm sealed it with" "$T/sealed.err" \
  && ok "a cache changed after sealing is refused" || fail "changed sealed cache: $(cat "$T/sealed.err")"
# Without the seal (as a cache written before seals), the training reader's finiteness check must catch it.
$PY -c "
import sys; f = open(sys.argv[1], 'r+b'); f.write(bytes(32)); f.close()" "$T/nan.h5"
if "$JWM" bench loader --cache "$T/nan.h5" --batches 50 --batch 2 --frames 2 --tokens 4 --width 8 --episodes 2 \
    --episode-len 12 --json > /dev/null 2> "$T/nan.err"; then
  fail "a cache with a NaN feature was read for training without complaint"
else
  grep -q "episode 2" "$T/nan.err" && grep -q "non-finite" "$T/nan.err" && ok "NaN feature refused naming episode 2" \
    || fail "NaN error does not name the episode: $(cat "$T/nan.err")"
fi

# A file with no checksums (written by h5py without fletcher32): reading it says so.
$PY - "$T/old.h5" <<'EOF2'
import sys, h5py, numpy as np
with h5py.File(sys.argv[1], "w") as f:
    a = f.attrs
    a["format_version"] = 1; a["complete"] = 1; a["env"] = "wall"; a["control_hz"] = 10.0
    a["provenance"] = "old"; a["n_episodes"] = 2
    a["action_dim"] = 2; a["proprio_dim"] = 2; a["state_dim"] = 2; a["height"] = 16; a["width"] = 16
    for i in range(2):
        g = f.create_group("episodes/%06d" % i); g.attrs["length"] = 3
        g.create_dataset("frames", data=np.zeros((3, 16, 16, 3), np.uint8), chunks=(1, 16, 16, 3))
        for k in ("actions", "proprio", "state"): g[k] = np.zeros((3, 2), np.float32)
EOF2
"$JWM" cache --data "$T/old.h5" --out "$T/old_c.h5" --quiet 2> "$T/old.err"
grep -q "no Fletcher-32 checksum" "$T/old.err" && ok "unchecked file announced" || fail "no warning for a file without checksums: $(cat "$T/old.err")"

# A crafted episode count is refused before any allocation (was std::bad_alloc).
cp "$T/old.h5" "$T/count.h5"
$PY -c "import h5py,sys; f=h5py.File(sys.argv[1],'r+'); f.attrs['n_episodes']=2**62" "$T/count.h5"
"$JWM" cache --data "$T/count.h5" --out "$T/count_c.h5" --quiet 2> "$T/count.err" && fail "n_episodes 2^62 accepted"
grep -q "n_episodes" "$T/count.err" && ! grep -q bad_alloc "$T/count.err" && ok "crafted n_episodes refused" \
  || fail "crafted n_episodes: $(cat "$T/count.err")"

if [ $fails -ne 0 ]; then echo "$fails failure(s)"; exit 1; fi
echo "all passed"
