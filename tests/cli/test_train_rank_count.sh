#!/usr/bin/env bash
# test_train_rank_count.sh — `jwm train` end to end at 1, 2 and 3 ranks on one cache and one global batch (6): the
# loss of every step agrees within 1e-6 (relative). Each rank count goes through the real sampler, loader and
# overlapped all-reduce (the trainer's unit tests slice batches by hand), so a rank reading another rank's part of
# the batch — e.g. every rank training on rank 0's shard, an 18 % loss difference at np 2 — fails here. Only the
# reduction order differs between rank counts (measured: ~1e-9).
# Usage: bash test_train_rank_count.sh <path-to-jwm> <source-dir>
set -u
JWM=$1
SRC=$2
. "$SRC/tests/cli/cli_test_lib.sh" train_rank_count
need_mpirun

. "$SRC/tests/cli/wall_cache.sh"
wall_cache_make "$T" 24 45 1
CFG=$(wall_cpu_config "$T") || exit 1
RUN=(--config "$CFG" --set data.cache="$T/cache.h5" --set predictor.depth=2 --set optimization.epochs=2
     --set optimization.iterations_per_epoch=4 --set optimization.global_batch=6 --set training.val_every=0 --quiet)

for np in 1 2 3; do
  mpirun --oversubscribe -n $np "$JWM" train "${RUN[@]}" --run-dir "$T/np$np" > "$T/np$np.log" 2>&1 \
    || { echo "FAIL: np $np: $(tail -3 "$T/np$np.log")"; exit 1; }
done
$PY - "$T"/np1/train.jsonl "$T"/np2/train.jsonl "$T"/np3/train.jsonl <<'PY' || fail "per-step losses differ across rank counts"
import json, sys
runs = [[json.loads(l) for l in open(p)] for p in sys.argv[1:]]
ref = runs[0]
assert len(ref) == 8, f"np 1: {len(ref)} steps, expected 8"
worst = 0.0
for np, run in zip((2, 3), runs[1:]):
    assert [r["step"] for r in run] == [r["step"] for r in ref], f"np {np}: other steps"
    for a, b in zip(ref, run):
        assert a["loss"]["rollout_t"] == b["loss"]["rollout_t"], f"np {np} step {a['step']}: another rollout prefix"
        for k in ("total", "tf_visual", "tf_proprio", "roll_visual", "roll_proprio"):
            xs, ys = a["loss"][k], b["loss"][k]
            xs, ys = (xs, ys) if isinstance(xs, list) else ([xs], [ys])  # the rollout terms: one per step
            assert len(xs) == len(ys), f"np {np} step {a['step']} loss.{k}: {len(ys)} values vs {len(xs)}"
            for x, y in zip(xs, ys):
                d = abs(x - y) / max(1.0, abs(x))
                worst = max(worst, d)
                assert d <= 1e-6, f"np {np} step {a['step']} loss.{k}: {y!r} vs np 1 {x!r} (relative {d:.3g} > 1e-6)"
print(f"ok: np 1, 2, 3: 8 steps, every loss term within {worst:.3g} (relative; bound 1e-6)")
PY

echo "$fails failure(s)"
[ "$fails" = 0 ]
