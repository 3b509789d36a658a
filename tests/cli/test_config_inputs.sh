#!/usr/bin/env bash
# test_config_inputs.sh — issue 21 classes 6 and 7 at the command line: sizes never wrap and never end in a nameless
# std::bad_alloc (each in-range size below ended in `jwm: error: std::bad_alloc`, embed_dim 2^62 in a segfault);
# configs mean one thing (duplicate keys, `epochs: 010`, `epochs: 0`, a budget below one candidate, an alias bomb).
# Every case: exit 1 (not a signal), one error line naming the key (and the bytes, for memory), no checkpoint left.
# Usage: bash test_config_inputs.sh <path-to-jwm> <source-dir>
set -u
JWM=$1
SRC=$2
. "$SRC/tests/cli/cli_test_lib.sh" config_inputs
. "$SRC/tests/cli/wall_cache.sh"
# One stated budget for every machine this runs on (the default is the machine's physical memory): 16 GiB. Each
# case below needs more than the machine this was written on has (23 GiB), where each was a bare std::bad_alloc.
export JWM_MEMORY_BUDGET_MB=16384
wall_cache_make "$T" 6 24 3
CFG=$(wall_cpu_config "$T")
SHORT=(--set data.cache="$T/cache.h5" --set data.val_frames=4 --set training.val_steps=2 --set optimization.epochs=1
       --set optimization.iterations_per_epoch=1)

# one_line_error <name> <pattern...>: $T/err holds one line matching every pattern; $rc was 1.
one_line_error() {
  local name=$1; shift
  [ "$rc" = 1 ] || { fail "$name: exit $rc, expected 1: $(tail -2 "$T/err")"; return; }
  [ "$(grep -c . "$T/err")" = 1 ] || { fail "$name: expected one error line, got: $(cat "$T/err")"; return; }
  for p in "$@"; do grep -qF -- "$p" "$T/err" || { fail "$name: error lacks '$p': $(cat "$T/err")"; return; }; done
  grep -q "bad_alloc" "$T/err" && { fail "$name: $(cat "$T/err")"; return; }
  ok "$name: $(cut -c1-160 "$T/err")"
}
train_case() {  # train_case <name> <patterns (|-separated)> <--set ...>
  local name=$1 pats=$2; shift 2
  rm -rf "$T/run"
  timeout 300 "$JWM" train --config "$CFG" "${SHORT[@]}" "$@" --run-dir "$T/run" > /dev/null 2> "$T/err"
  rc=$?
  IFS='|' read -r -a P <<< "$pats"
  one_line_error "$name" "${P[@]}"
  ls "$T"/run/checkpoints/*/checksums.json > /dev/null 2>&1 && fail "$name: left a checkpoint"
}

# ---- class 6: sizes
train_case "embed_dim 2^62 (depth 4, proprio none)" "predictor: key 'embed_dim' = 4611686018427387904|expected an integer 1..2^24" \
  --set predictor.embed_dim=4611686018427387904 --set predictor.depth=4 --set predictor.proprio=none
train_case "global_batch 2^20" "optimization.global_batch = 1048576|training activations: needs|GiB), more than the memory budget" \
  --set optimization.global_batch=1048576
train_case "val_batch 2^20" "training.val_batch = 1048576: validation activations: needs|more than the memory budget" \
  --set training.val_batch=1048576
train_case "embed_dim 10^6" "P=1000000|needs|more than the memory budget" \
  --set predictor.embed_dim=1000000 --set predictor.heads=1
train_case "depth 10^5" "depth=100000|needs|more than the memory budget" \
  --set predictor.depth=100000
train_case "depth 10^8" "key 'depth' = 100000000: expected an integer 1..10^5" --set predictor.depth=100000000
train_case "mlp_hidden 2^24" "F=16777216|more than the memory budget" \
  --set predictor.mlp_hidden=16777216 --set predictor.embed_dim=4048

# A real checkpoint, then the same with embed_dim 2^62 in its predictor config and no checksums: eval refuses.
rm -rf "$T/run"
"$JWM" train --config "$CFG" "${SHORT[@]}" --run-dir "$T/run" > "$T/train.log" 2>&1 || fail "train: $(tail -3 "$T/train.log")"
CK=$T/run/checkpoints/epoch-0001
cp -rL "$CK" "$T/huge"
rm -f "$T/huge/checksums.json"
$PY - "$T/huge/model.safetensors" <<'PYEOF' || fail "rewrite the checkpoint's metadata"
import json, struct, sys
p = sys.argv[1]
b = open(p, "rb").read()
n = struct.unpack("<Q", b[:8])[0]
h = json.loads(b[8:8 + n])
cfg = json.loads(h["__metadata__"]["jwm.predictor_config"])
cfg.update(embed_dim=2 ** 62, depth=4, proprio="none")
h["__metadata__"]["jwm.predictor_config"] = json.dumps(cfg)
hb = json.dumps(h).encode()
hb += b" " * (-len(hb) % 8)
open(p, "wb").write(struct.pack("<Q", len(hb)) + hb + b[8 + n:])
PYEOF
TRUST=()
"$JWM" eval --help 2>&1 | grep -q -- --trust-unverified && TRUST=(--trust-unverified)
timeout 120 "$JWM" eval --checkpoint "$T/huge" "${TRUST[@]}" --env wall --set episodes=1 --out "$T/eo" > /dev/null 2> "$T/err0"
rc=$?
grep -v "^jwm: warning: .*no checksums.json: read unverified" "$T/err0" > "$T/err"  # the --trust-unverified warning
one_line_error "eval on a checkpoint with embed_dim 2^62" "key 'embed_dim' = 4611686018427387904" "expected an integer 1..2^24"

eval_case() {  # eval_case <name> <patterns (|-separated)> <--set ...>
  local name=$1 pats=$2; shift 2
  rm -rf "$T/eo"
  timeout 300 "$JWM" eval --checkpoint "$CK" --env wall --set episodes=1 --set max_steps=1 "$@" --out "$T/eo" \
    > /dev/null 2> "$T/err"
  rc=$?
  IFS='|' read -r -a P <<< "$pats"
  one_line_error "$name" "${P[@]}"
  ls "$T"/eo/*.csv > /dev/null 2>&1 && fail "$name: wrote results $(ls "$T"/eo/*.csv)"
}
eval_case "planner samples 2^20 x horizon 4096" "key 'samples' = 1048576 (horizon 4096|planner candidate buffers: needs|more than the memory budget" \
  --set samples=1048576 --set horizon=4096 --set act_steps=1
# ---- class 7: configs mean one thing
eval_case "memory_mb 1e-300" "(eval.memory_mb) 1e-300 MB is below one candidate's inference activations" --set memory_mb=1e-300

sed -e 's/^  epochs: .*/  epochs: 010/' "$CFG" > "$T/octal.yaml"
grep -q "epochs: 010" "$T/octal.yaml" || fail "no epochs line to replace"
"$JWM" train --config "$T/octal.yaml" --set data.cache="$T/cache.h5" --run-dir "$T/run2" > /dev/null 2> "$T/err"
rc=$?
one_line_error "epochs: 010" "key 'optimization.epochs' = '010': expected an integer without leading zeros"
for e in 0 -1; do
  "$JWM" train --config "$CFG" --set data.cache="$T/cache.h5" --set optimization.epochs=$e --run-dir "$T/run2" \
    > /dev/null 2> "$T/err"
  rc=$?
  one_line_error "epochs: $e" "key 'optimization.epochs' = $e: expected 1..10^6"
  grep -q warmup "$T/err" && fail "epochs: $e names warmup: $(cat "$T/err")"
done
{ cat "$CFG"; printf 'optimization:\n  epochs: 3\n'; } > "$T/dup_section.yaml"
"$JWM" train --config "$T/dup_section.yaml" --set data.cache="$T/cache.h5" --run-dir "$T/run2" > /dev/null 2> "$T/err"
rc=$?
one_line_error "a section given twice" "dup_section.yaml: key 'optimization' is given twice"
sed -e 's/^\(  global_batch: .*\)/\1\n  global_batch: 8/' "$CFG" > "$T/dup_key.yaml"
"$JWM" train --config "$T/dup_key.yaml" --set data.cache="$T/cache.h5" --run-dir "$T/run2" > /dev/null 2> "$T/err"
rc=$?
one_line_error "a key given twice" "dup_key.yaml: key 'global_batch' is given twice"
{ cat "$CFG"; echo "eval: {env: wall, episodes: 2, episodes: 3}"; } > "$T/dup_eval.yaml"
"$JWM" eval --config "$T/dup_eval.yaml" --checkpoint "$CK" --out "$T/eo" > /dev/null 2> "$T/err"
rc=$?
one_line_error "an eval key given twice" "dup_eval.yaml: key 'episodes' is given twice"

# A billion laughs: 12 levels of 10 aliases (10^12 nodes expanded, 700 bytes): refused within a second.
{ echo "a0: &a0 [x, x, x, x, x, x, x, x, x, x]"
  for i in $(seq 1 11); do p="*a$((i - 1))"; echo "a$i: &a$i [$p, $p, $p, $p, $p, $p, $p, $p, $p, $p]"; done
  cat "$CFG"; } > "$T/bomb.yaml"
for cmd in "train --config $T/bomb.yaml --run-dir $T/run3" "eval --config $T/bomb.yaml --checkpoint $CK --out $T/eo" \
           "model-info --config $T/bomb.yaml"; do
  start=$(date +%s%N)
  timeout 60 "$JWM" $cmd > /dev/null 2> "$T/err"
  rc=$?
  ms=$(( ($(date +%s%N) - start) / 1000000 ))
  one_line_error "alias bomb: ${cmd%% *}" "bomb.yaml: the YAML expands to more than 100000 nodes"
  # (the parse itself is pinned below 1 s in tests/model/test_config_fields.cpp; this bound allows for a loaded machine)
  [ "$ms" -lt 10000 ] || fail "alias bomb: ${cmd%% *} took $ms ms"
done
[ -e "$T/run3/checkpoints" ] && fail "alias bomb: train left a run"

[ $fails = 0 ] && echo PASS || { echo "$fails failure(s)"; exit 1; }
