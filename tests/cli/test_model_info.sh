#!/usr/bin/env bash
# jwm model-info: paper config gives the reference parameter count; bad configs fail with one line, nonzero.
set -u
JWM="$1"; SRC="$2"; T="$(mktemp -d)"; trap 'rm -rf "$T"' EXIT
fail() { echo "FAIL: $*"; exit 1; }
out="$("$JWM" model-info --config "$SRC/configs/predictor/wall_adaln.yaml" --tensors)" || fail "model-info exited $?"
echo "$out" | grep -q "parameters: 17626528 " || fail "paper parameter count: $out"
echo "$out" | grep -q "predictor_blocks.5.adaLN_modulation.1.weight" || fail "tensor list"
echo "$out" | grep -q "planning   (K=300, window=2)" || fail "planning arena line"
echo "$out" | grep -q "planning, chunked (2 candidates per chunk, as jwm eval with memory_mb 2048)" || fail "chunked planning arena line"
# fused attention: training keeps the row log-sum-exp (6 blocks x 8 x 16 heads x 1024 tokens x 4 B = 3.0 MiB), no probabilities
echo "$out" | grep -qE "attention row stats +3.0 MiB" || fail "attention row stats: $out"
if echo "$out" | grep -qi "probabilit"; then fail "training activations hold attention probabilities: $out"; fi
printf 'predictor:\n  variant: adaln\n  depht: 6\n' > "$T/bad.yaml"
err="$("$JWM" model-info --config "$T/bad.yaml" 2>&1)"; rc=$?
[ $rc -ne 0 ] || fail "bad key accepted"
[ "$(echo "$err" | wc -l)" -eq 1 ] || fail "error is not one line: $err"
echo "$err" | grep -q "bad.yaml: predictor: unknown key 'depht'" || fail "error does not name file and key: $err"
err="$("$JWM" model-info --config "$T/missing.yaml" 2>&1)"; rc=$?
[ $rc -ne 0 ] && echo "$err" | grep -q "missing.yaml: cannot open" || fail "missing file: $err"
# the paper-scale run configs (configs/train/*_paper.yaml): the reference's parameter counts (jepa-wms-code.md §1:
# Wall 17,626,480 + the 48 of its proprio Conv1d; DROID 228,835,328), and every section validates up to the point
# where `jwm train` needs the DINO feature cache, which it names
for spec in wall:17626528 pointmaze:17626560 pusht:17626560 tabletop:17636608 droid:228835328; do
  env=${spec%%:*} n=${spec#*:} cfg="$SRC/configs/train/${env}_paper.yaml"
  out="$("$JWM" model-info --config "$cfg" 2>&1)" || fail "$env paper model-info: $out"
  echo "$out" | grep -q "parameters: $n " || fail "$env paper parameter count (expected $n): $(echo "$out" | sed -n 2p)"
  err="$(cd "$T" && "$JWM" train --config "$cfg" --run-dir "$T/run_$env" 2>&1)" && fail "$env paper train without a cache exited 0"
  [ "$(echo "$err" | wc -l)" -eq 1 ] && echo "$err" | grep -qE "(wall|pointmaze|pusht|tabletop)_dinov2.h5: file not found|droid_dinov3.h5: file not found" \
    || fail "$env paper config: expected only the missing cache to stop it: $err"
  [ ! -e "$T/run_$env" ] || fail "$env: a run directory was created before the cache was checked"
done
echo "1 passed, 0 failed"
