#!/usr/bin/env bash
# The benches at the small shapes users train (issue 20): the cpu configs are named cases; a fraction of peak is a
# fraction (or null with "noisy" when the machine made it impossible), the split adds up and no part is negative;
# the planner bench times the eval's chunk rule, and model-info reports the same chunk for the same config and budget.
set -u
JWM="$1"; SRC="$2"
. "$SRC/tests/cli/cli_test_lib.sh" bench_small
CFG="$SRC/configs/train/wall_cpu.yaml"
"$JWM" bench predictor --case wall_cpu --batch 4 --iters 2 --no-pytorch --precision fp32 --json > "$T/pred.json" 2> "$T/pred.err" \
  || { echo "FAIL: bench predictor --case wall_cpu exited $?: $(tail -3 "$T/pred.err")"; exit 1; }
"$PY" - "$T/pred.json" <<'PY' || fail "bench predictor wall_cpu JSON"
import json, sys
rows = [json.loads(l) for l in open(sys.argv[1]) if l.strip()]
assert [(r["case"], r["mode"]) for r in rows] == [("wall_cpu", "train"), ("wall_cpu", "infer")], rows
for r in rows:
    f = r["fraction_of_peak"]
    assert f is None or 0 < f <= 1, r            # never an impossible figure
    assert (f is None) <= r["noisy"], r          # a withheld figure says why
    lo, hi = r["fraction_of_peak_range"]
    assert 0 < lo <= hi, r
    for k in ("matmul_ms", "attention_ms", "elementwise_ms"):
        assert r[k] >= 0, (k, r)
    assert abs(r["matmul_ms"] + r["attention_ms"] + r["elementwise_ms"] - r["mean_ms"]) < 1e-6 * r["mean_ms"] + 1e-9, r
    assert r["gflop_per_iter"] > 0 and r["batch"] == 4, r
print("ok: bench predictor wall_cpu JSON")
PY
"$JWM" bench planner --case wall_cpu --iterations 1 --reps 2 --samples 40 --memory-mb 0.2 --no-pytorch --json \
  > "$T/plan.json" 2> "$T/plan.err" || { echo "FAIL: bench planner exited $?: $(tail -3 "$T/plan.err")"; exit 1; }
out="$("$JWM" model-info --config "$CFG" --candidates 40 --window 2 --memory-mb 0.2)" || fail "model-info exited $?"
chunk="$(printf '%s\n' "$out" | sed -n 's/^planning, chunked (\([0-9]*\) candidates per chunk.*/\1/p')"
"$PY" - "$T/plan.json" "$chunk" <<'PY' || fail "bench planner wall_cpu JSON and model-info chunk"
import json, sys
r = [json.loads(l) for l in open(sys.argv[1]) if l.strip()]
assert len(r) == 1 and r[0]["case"] == "wall_cpu", r
r = r[0]
# 0.2 MB holds fewer than 40 candidates' activations at this width: the budget, not the cache rule, sets the chunk
assert 1 <= r["chunk"] < 40 and r["chunk"] == int(sys.argv[2]), (r["chunk"], sys.argv[2])
assert r["samples"] == 40 and r["iterations"] == 1 and r["gflop_per_replan"] > 0, r
f = r["fraction_of_peak"]
assert f is None or 0 < f <= 1, r
assert r["replan_s"] > 0 and r["replan_cpu_s"] > 0, r
print("ok: bench planner chunk", r["chunk"], "= model-info's")
PY
# a budget below one candidate is refused with one line naming the key
err="$("$JWM" model-info --config "$CFG" --memory-mb 0.000001 2>&1 >/dev/null)"; rc=$?
{ [ $rc -ne 0 ] && [ "$(printf '%s\n' "$err" | wc -l)" -eq 1 ] && [[ "$err" == *"eval.memory_mb"* ]]; } \
  || fail "model-info --memory-mb below one candidate: rc $rc: $err"
[ $fails -eq 0 ] && echo PASS || exit 1
