#!/usr/bin/env bash
# jwm model-info: paper config gives the reference parameter count; bad configs fail with one line, nonzero.
set -u
JWM="$1"; SRC="$2"; T="$(mktemp -d)"; trap 'rm -rf "$T"' EXIT
fail() { echo "FAIL: $*"; exit 1; }
out="$("$JWM" model-info --config "$SRC/configs/predictor/wall_adaln.yaml" --tensors)" || fail "model-info exited $?"
echo "$out" | grep -q "parameters: 17626528 " || fail "paper parameter count: $out"
echo "$out" | grep -q "predictor_blocks.5.adaLN_modulation.1.weight" || fail "tensor list"
echo "$out" | grep -q "planning   (K=300, window=2)" || fail "planning arena line"
echo "$out" | grep -q "planning, chunked (2 candidates per chunk)" || fail "chunked planning arena line"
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
echo "1 passed, 0 failed"
