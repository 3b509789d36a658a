#!/usr/bin/env bash
# jwm bench train --json: one JSON object per (case, ranks), and figures that hold together: the step split adds
# up, the hidden fractions are fractions, rank 0's skew lies within the ranks' spread, the 2-rank run reduces the
# arena while the 1-rank run has nothing to reduce.
set -u
JWM="$1"; SRC="$2"
. "$SRC/tests/cli/cli_test_lib.sh" bench_train
need_mpirun
"$JWM" bench train --case cpu --iters 1 --batch 1 --json > "$T/out.json" 2> "$T/err.txt" \
  || { echo "FAIL: bench train exited $?: $(tail -3 "$T/err.txt")"; exit 1; }
"$PY" - "$T/out.json" <<'EOF' || fail "bench train JSON"
import json, sys
rows = [json.loads(l) for l in open(sys.argv[1]) if l.strip()]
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
for k in ("allreduce_hidden_fraction", "allreduce_hidden_fraction_net", "allreduce_hidden_fraction_excl_skew"):
    assert 0 <= two[k] <= 1, (k, two[k])
assert 0 <= two["allreduce_exposed_ms"] and 0 <= two["rank_skew_ms"] <= two["rank_spread_ms"] + 1e-9, two
assert abs(two["weak_scaling_efficiency"] - one["step_ms"] / two["step_ms"]) < 1e-9, two
print("ok: bench train JSON")
EOF
[ "$fails" -eq 0 ] && echo "1 passed, 0 failed" || exit 1
