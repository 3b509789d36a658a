#!/usr/bin/env bash
# jwm bench train --json, for both --progress modes: one JSON object per (case, ranks), and figures that hold
# together: the step split adds up, the hidden fractions are fractions, rank 0's skew lies within the ranks'
# spread, the 2-rank run reduces the arena while the 1-rank run has nothing to reduce; a bad mode is refused.
set -u
JWM="$1"; SRC="$2"
. "$SRC/tests/cli/cli_test_lib.sh" bench_train
need_mpirun
for mode in calls thread; do
"$JWM" bench train --case cpu --iters 3 --batch 1 --progress $mode --json > "$T/out.json" 2> "$T/err.txt" \
  || { echo "FAIL: bench train --progress $mode exited $?: $(tail -3 "$T/err.txt")"; exit 1; }
"$PY" - "$T/out.json" $mode <<'EOF' || fail "bench train --progress $mode JSON"
import json, sys
rows = [json.loads(l) for l in open(sys.argv[1]) if l.strip()]
assert all(r["reduce_progress"] == sys.argv[2] for r in rows), rows
assert [(r["case"], r["ranks"]) for r in rows] == [("cpu", 1), ("cpu", 2)], rows
one, two = rows
for r in rows:
    parts = r["forward_ms"] + r["backward_ms"] + r["allreduce_wait_ms"] + r["optimizer_ms"] + r["loader_wait_ms"]
    # the step also holds the loss reduction, the clip and the zeroing: the parts are most of it, never more
    assert 0.8 * r["step_ms"] <= parts <= r["step_ms"] * 1.001, (parts, r["step_ms"])
    assert r["params"] == 7116460 and r["batch_per_rank"] == 1 and r["threads_per_rank"] == 1, r
    assert r["gflop_per_step"] > 0
assert one["allreduce_hidden_fraction"] is None and one["allreduce_wait_ms"] == 0, one
assert two["allreduce_blocking_ms"] > 0, two
# the fractions are what the reported times say (bench/bench_train.cpp's definitions, clamped to [0, 1])
block = two["allreduce_blocking_ms"]
for k, exposed in (("allreduce_hidden_fraction", two["allreduce_wait_ms"]),
                   ("allreduce_hidden_fraction_net", two["allreduce_wait_ms"] + two["allreduce_progress_ms"]),
                   ("allreduce_hidden_fraction_excl_skew", two["allreduce_exposed_ms"])):
    assert abs(two[k] - min(1.0, max(0.0, 1 - exposed / block))) < 1e-9, (k, two[k], exposed, block)
# and the reduction overlaps at all: the head's chunks are started at the start of the backward, on both ranks
# (they start each step together, after a barrier), and progress is made after every GEMM of the rest of the
# backward (calls) or every ~20 us (thread), so some chunks are complete when the step's finish() is entered
assert 0 < two["chunks_done_before_wait"] <= 1, two["chunks_done_before_wait"]
assert one["chunks_done_before_wait"] == 1, one
print("chunks done before the wait:", two["chunks_done_before_wait"], "hidden:", two["allreduce_hidden_fraction"])
assert 0 <= two["allreduce_exposed_ms"] and 0 <= two["rank_skew_ms"] <= two["rank_spread_ms"] + 1e-9, two
assert abs(two["weak_scaling_efficiency"] - one["step_ms"] / two["step_ms"]) < 1e-9, two
print("ok: bench train --progress", sys.argv[2], "JSON")
EOF
done
"$JWM" bench train --progress sometimes > /dev/null 2> "$T/bad.txt" && fail "--progress sometimes accepted"
grep -q "progress" "$T/bad.txt" || fail "bad --progress: $(cat "$T/bad.txt")"
[ "$fails" -eq 0 ] && echo "1 passed, 0 failed" || exit 1
