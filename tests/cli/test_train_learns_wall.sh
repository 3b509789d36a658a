#!/usr/bin/env bash
# test_train_learns_wall.sh — learning on real Wall data (issue 8): a short `jwm train` on a small Wall cache made by
# gen-data + cache (pyramid features, standardized per token and channel as configs/train/wall_cpu.yaml does) ends
# with a validation 1-step L2 well below the copy-last-frame baseline, and below it at every unroll step; the noisy-
# action variant is worse than the true actions (the model uses them). The run's norm_stats.json carries the feature
# statistics and the checkpoint plans in raw feature space (eval on 2 episodes runs).
# Usage: bash test_train_learns_wall.sh <path-to-jwm> <source-dir>
set -u
JWM=$1
SRC=$2
. "$SRC/tests/cli/cli_test_lib.sh" learn

. "$SRC/tests/cli/wall_cache.sh"
wall_cache_make "$T" 64 50 7
CFG=$(wall_cpu_config "$T") || exit 1

# a 700-step run at the constant LR this bound was set for: the config's cosine decay (meant for 60 epochs) would
# spend half of these few steps below a quarter of the peak LR
"$JWM" train --config "$CFG" --set data.cache="$T/cache.h5" --set predictor.depth=2 --set optimization.final_lr=5.0e-4 \
  --set optimization.epochs=1 --set optimization.iterations_per_epoch=700 --set optimization.global_batch=8 \
  --set training.val_every=175 --set training.val_batch=8 --run-dir "$T/run" --quiet > "$T/train.log" 2>&1 \
  || { echo "FAIL: train: $(tail -5 "$T/train.log")"; exit 1; }

$PY - "$T/run" <<'PY' || fails=$((fails + 1))
import json, sys
run = sys.argv[1]
recs = [json.loads(l) for l in open(run + "/val.jsonl")]
last = recs[-1]
l2, c2, n2 = last["l2"], last["copy_l2"], last["noisy_l2"]
print("val step %d: L2 per unroll step %s, copy %s, noisy %s" % (last["step"], [round(x, 4) for x in l2],
      [round(x, 4) for x in c2], [round(x, 4) for x in n2]))
bad = []
if not l2[0] < 0.5 * c2[0]: bad.append("1-step L2 %.4g not below half the copy baseline %.4g" % (l2[0], c2[0]))
if not all(a < b for a, b in zip(l2, c2)): bad.append("some unroll step is not below the copy baseline")
if not n2[0] > l2[0]: bad.append("noisy actions (%.4g) no worse than true actions (%.4g)" % (n2[0], l2[0]))
st = json.load(open(run + "/norm_stats.json"))
if len(st.get("feature_mean", [])) != 64 * 12: bad.append("norm_stats.json lacks the 64x12 feature statistics")
for b in bad: print("FAIL:", b)
sys.exit(1 if bad else 0)
PY
[ "$fails" = 0 ] && ok "validation beats the copy-last-frame baseline"

"$JWM" eval --checkpoint "$T/run/checkpoints/latest" --env wall --set episodes=2 --set samples=32 --set iterations=3 \
  --out "$T/eval" --quiet > "$T/eval.log" 2>&1 && [ -s "$T/eval/eval.csv" ] && ok "eval of the standardized checkpoint" \
  || fail "eval: $(tail -3 "$T/eval.log")"

[ "$fails" = 0 ] && echo PASS || { echo "FAILED: $fails"; exit 1; }
