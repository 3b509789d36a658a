#!/usr/bin/env bash
# make_corpus.sh — (re)creates the seed corpus tests/fuzz/corpus/<harness>/ of the libFuzzer harnesses: small
# valid inputs of every reader, written by jwm itself where jwm writes the format (trajectories, caches), by
# tools/safetensors_io.py for safetensors, and copied from configs/ for the YAML loaders. Seeds stay small
# (a few KiB) so mutations stay fast. Deterministic: same jwm, same bytes.
# Usage: bash tests/fuzz/make_corpus.sh <path-to-jwm>
set -euo pipefail
JWM=$(realpath "$1")
cd "$(dirname "$0")/../.."
C=tests/fuzz/corpus
T=$(mktemp -d /tmp/jwm_make_corpus.XXXXXX)
trap 'rm -rf "$T"' EXIT
export OMP_NUM_THREADS=1
rm -rf "$C"
mkdir -p "$C"/{safetensors,trajectory,feature_cache,trajectory_file,feature_cache_file,model_config,run_config,actions_csv,eval_records,run_dir}

# trajectories (the file-level harness; the sealed ones are also the bases the in-process harness edits): two envs (2-d and 4-d proprio), 8x8 frames, 2 episodes of 3 steps; one deflated and one
# without checksums (an h5py copy with the filters dropped: what files written before Fletcher-32 look like)
"$JWM" gen-data --env wall --episodes 2 --steps 3 --render-size 8 --seed 1 --out "$C/trajectory_file/wall.h5" --no-progress
"$JWM" gen-data --env pointmaze --episodes 1 --steps 2 --render-size 8 --seed 2 --out "$C/trajectory_file/pointmaze.h5" --no-progress
/usr/bin/python3 - "$C/trajectory_file/wall.h5" "$C/trajectory_file/wall_unchecked.h5" <<'PY'
import sys, h5py
src, dst = sys.argv[1], sys.argv[2]
with h5py.File(src, "r") as a, h5py.File(dst, "w", libver="earliest") as b:
    for k, v in a.attrs.items(): b.attrs[k] = v
    def copy(name, obj):
        if isinstance(obj, h5py.Group):
            g = b.require_group(name)
            for k, v in obj.attrs.items(): g.attrs[k] = v
        else:
            d = b.create_dataset(name, data=obj[()], chunks=obj.chunks)
            for k, v in obj.attrs.items(): d.attrs[k] = v
    a.visititems(copy)
PY

# feature caches of those: pyramid encoder at resolution 8, fp32, and fp16 + deflate
"$JWM" cache --data "$C/trajectory_file/wall.h5" --out "$C/feature_cache_file/f32.h5" --encoder pyramid --resolution 8 --quiet
"$JWM" cache --data "$C/trajectory_file/pointmaze.h5" --out "$C/feature_cache_file/f16z.h5" --encoder pyramid --resolution 8 \
  --dtype fp16 --compress 1 --quiet

# safetensors: every float dtype the reader converts, an integer tensor, metadata, an empty tensor
/usr/bin/python3 - "$C/safetensors" <<'PY'
import sys, numpy as np, torch
sys.path.insert(0, "tools")
from safetensors_io import write_safetensors
d = sys.argv[1]
r = np.arange(6, dtype=np.float64).reshape(2, 3) / 7 - 0.3
write_safetensors(f"{d}/floats.safetensors",
                  [("a.weight", r, "F32"), ("b", r, "F16"), ("c", torch.tensor(r), "BF16"), ("d", r, "F64")],
                  {"jwm.predictor_config": '{"variant": "adaln", "depth": 1}', "format": "pt"})
write_safetensors(f"{d}/ints.safetensors", [("i", np.arange(4), "I64"), ("u", np.arange(3), "U8")], None)
write_safetensors(f"{d}/empty.safetensors", [("e", np.zeros((0, 3)), "F32")], {}, metadata_last=True)
PY

# YAML: the shipped configs and a minimal one
cp configs/predictor/wall_adaln.yaml configs/predictor/wall_sequence_rope.yaml "$C/model_config/"
printf 'predictor:\n  variant: adaln_zero\n  depth: 1\n  frames: 2\n' > "$C/model_config/minimal.yaml"
cp configs/train/wall_cpu.yaml "$C/run_config/"
printf 'predictor: {variant: adaln, encoder_dim: 12, embed_dim: 16, depth: 1, heads: 2, frames: 3, grid_h: 2, grid_w: 2}\ndata: {cache: c.h5, encoder: pyramid, frames: 3}\noptimization: {lr: 1.0e-3, epochs: 1, global_batch: 2}\ntraining: {rollout_steps: 1, seed: 7}\n' \
  > "$C/run_config/flow.yaml"

# the in-process HDF5 harnesses (tests/fuzz/fuzz_hdf5_edit.h): byte 0 picks the base file, the rest are edits;
# seeds: each base unchanged, and one edit each of a few kinds (attribute i64 / string, dataset values, rename)
for b in 0 1; do
  printf "\\x0$b" > "$C/trajectory/base$b"; printf "\\x0$b" > "$C/feature_cache/base$b"
  printf "\\x0$b\\x00\\x05\\x00\\x00\\x14" > "$C/trajectory/attr_root$b"
  printf "\\x0$b\\x00\\x05\\x00\\x00\\x14" > "$C/feature_cache/attr_root$b"
  printf "\\x0$b\\x05\\x02\\x00\\x05\\x05\\x00\\x02\\x14\\x15" > "$C/trajectory/values$b"
  printf "\\x0$b\\x05\\x02\\x00\\x05\\x05\\x00\\x02\\x14\\x15" > "$C/feature_cache/values$b"
done

# episode records of jwm eval / sweep (eval/plan/episode_record.h): two records, and a torn last line
printf '%s\n' '{"costs":[[1.5,0.25]],"episode":0,"episode_seconds":0.5,"final_dist":3.25,"final_state":[20.0,21.5],"goal_state":[20.0,20.0],"init_state":[10.0,12.0],"plan_seconds":0.25,"seed":1,"success":true}' \
  '{"costs":[[2.0],[1.0]],"episode":1,"episode_seconds":1.0,"final_dist":7.0,"final_state":[1.0,2.0],"goal_state":[3.0,4.0],"init_state":[5.0,6.0],"plan_seconds":0.5,"seed":2,"success":false}' \
  > "$C/eval_records/two.jsonl"
printf '{"costs":[],"episode":3,"episode_seconds":0,"final_dist":0,"final_state":[],"goal_state":[],"init_state":[],"plan_seconds":0,"seed":4,"success":false}\n{"episode":4,"se' \
  > "$C/eval_records/torn.jsonl"

# run directory (trainer/run_dir.h): run.json as jwm writes it, one without the optional keys, a truncated one and
# one with a negative pid; run.lock holder lines: valid, without newline, truncated, a pid out of range
printf '%s\n' '{
  "cache": {
    "identity": "seal:0123456789abcdef",
    "path": "runs/wall.cache.h5"
  },
  "config_hash": "8c1f0e5d2a",
  "created": {
    "host": "node1",
    "pid": 4242,
    "utc": "2026-12-21T22:00:00Z"
  },
  "format": "jwm-run",
  "format_version": 1
}' > "$C/run_dir/run.json"
printf '{"format":"jwm-run","config_hash":"h","cache":{"identity":"head-tail:ab"}}' > "$C/run_dir/minimal.json"
printf '{"format": "jwm-run", "format_version": 1, "config_hash": "8c1f", "cache": {"ident' > "$C/run_dir/truncated.json"
printf '{"format":"jwm-run","config_hash":"h","cache":{"identity":"x"},"created":{"host":"n","pid":-1,"utc":"u"}}' \
  > "$C/run_dir/negative_pid.json"
printf 'pid 4242 on node1 since 2026-12-21T22:00:00Z\n' > "$C/run_dir/run.lock"
printf 'pid 1 on ? since 2026-12-21T22:00:00Z' > "$C/run_dir/no_newline.lock"
printf 'pid 4242 on node1 sin' > "$C/run_dir/truncated.lock"
printf 'pid 2147483648 on node1 since 2026-12-21T22:00:00Z\n' > "$C/run_dir/big_pid.lock"

# actions CSV: header + 2-d rows, 4-d rows, spaces/CR/exponents
printf 'a0,a1\n0.1,-0.2\n1e-3,5\n' > "$C/actions_csv/header.csv"
printf '1,2,3,4\n-1.5,0,0,2.25\n' > "$C/actions_csv/four.csv"
printf ' 0.5 , 1 \r\n\n-2,3E+2\r\n' > "$C/actions_csv/spaces.csv"
du -sh "$C"/* | sed 's|^|corpus: |'
