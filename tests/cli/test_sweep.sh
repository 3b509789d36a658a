#!/usr/bin/env bash
# test_sweep.sh — `jwm sweep` on two checkpoints of a tiny `jwm train` run (epoch-0001, epoch-0002) × 2 planners ×
# 2 objectives: the CSV and Markdown tables have every cell with mean ± standard error; a re-run skips every
# finished cell (says so, runs no episode, leaves the tables byte-identical); a sweep killed (SIGKILL) half-way and
# resumed on another rank count gives the same table and the same per-episode results as the uninterrupted one,
# and skips exactly the cells finished before the kill. Results belong to their checkpoint by content: eval --out
# for X then Y is refused, X under another name is accepted; a sweep over two runs' checkpoints/latest gets two cells,
# and refuses a cell whose latest has moved to another checkpoint.
# Bad input: one line, non-zero exit.
# Usage: bash test_sweep.sh <path-to-jwm> <source-dir>
set -u
JWM=$1
SRC=$2
. "$SRC/tests/cli/cli_test_lib.sh" sweep
BG=
CLI_CLEANUP='[ -n "$BG" ] && kill -9 $BG 2>/dev/null'
MPI="mpirun --oversubscribe"

. "$SRC/tests/cli/wall_cache.sh"
wall_cache_make "$T" 16 30 1
CFG=$(wall_cpu_config "$T") || exit 1
"$JWM" train --config "$CFG" --set data.cache="$T/cache.h5" --set predictor.depth=1 \
  --set optimization.epochs=2 --set optimization.iterations_per_epoch=2 --set optimization.global_batch=2 \
  --set training.val_every=0 --run-dir "$T/run" --quiet > "$T/train.log" 2>&1 \
  || { echo "FAIL: train: $(cat "$T/train.log")"; exit 1; }

# 2 checkpoints x {cem, cmaes} x {L1, L2} = 8 cells of 3 episodes (two replans each)
ARGS=(--checkpoints "$T/run/checkpoints/epoch-*" --planners cem,cmaes --objectives L1,L2 --set env=wall
      --set episodes=3 --set samples=24 --set elites=4 --set iterations=3 --set max_steps=60)
CELLS=8
records() { cat "$T/$1"/epoch-*/*/episodes.r*.jsonl 2>/dev/null | wc -l; }
# per-episode columns that must not depend on rank count or interruption (timings excluded)
stable_cells() { for f in "$T/$1"/epoch-*/*/episodes.csv; do echo "${f#"$T/$1"}"; cut -d, -f1-4,7-8 "$f"; done; }
# sweep.csv without plan_s (a timing) and without the checkpoint path's directory part
table() { cut -d, -f1-9 "$T/$1/sweep.csv" | sed "s#$T/run/checkpoints/##"; }

$MPI -n 1 "$JWM" sweep "${ARGS[@]}" --out "$T/a" > "$T/a.log" 2>&1 || fail "sweep: $(tail -3 "$T/a.log")"
[ "$(records a)" = $((CELLS * 3)) ] || fail "expected $((CELLS * 3)) episode records, got $(records a)"
$PY - "$T/a/sweep.csv" "$T/a/sweep.md" "$T/a" <<'EOF' && ok "sweep.csv and sweep.md have all $CELLS cells with mean ± se" \
  || fail "tables: $(cat "$T/a/sweep.csv" "$T/a/sweep.md")"
import csv, glob, json, math, re, sys
rows = list(csv.DictReader(open(sys.argv[1])))
def summary(cell_dir):
    """Mean and standard error (sample std, n - 1) of success and end distance, from the cell's episode records."""
    recs = {}
    for f in glob.glob(cell_dir + "/episodes.r*.jsonl"):
        for line in open(f):
            j = json.loads(line)
            recs[j["episode"]] = j
    n = len(recs)
    out = []
    for xs in ([float(r["success"]) for r in recs.values()], [r["final_dist"] for r in recs.values()]):
        m = sum(xs) / n
        out += [m, math.sqrt(sum((x - m) ** 2 for x in xs) / (n - 1) / n)]
    return n, out
assert list(rows[0].keys()) == ["checkpoint", "planner", "objective", "alpha", "episodes", "success", "success_se",
                                "end_dist", "end_dist_se", "plan_s"], rows[0].keys()
cells = {(r["checkpoint"].rsplit("/", 1)[1], r["planner"], r["objective"]) for r in rows}
want = {(c, p, o) for c in ("epoch-0001", "epoch-0002") for p in ("cem", "cmaes") for o in ("L1", "L2")}
assert len(rows) == 8 and cells == want, cells
for r in rows:
    assert int(r["episodes"]) == 3 and float(r["alpha"]) == 0.1
    got = [float(r[k]) for k in ("success", "success_se", "end_dist", "end_dist_se")]
    n, ref = summary("%s/%s/%s_%s_a0.1" % (sys.argv[3], r["checkpoint"].rsplit("/", 1)[1], r["planner"], r["objective"]))
    # the table prints 6 decimals: equal to the independent values within half a unit of the last one
    assert n == 3 and all(abs(g - w) <= 5.1e-7 for g, w in zip(got, ref)), (r, ref)
md = open(sys.argv[2]).read().splitlines()
assert md[0].startswith("| checkpoint | planner | objective | α | episodes | success | end distance"), md[0]
assert re.fullmatch(r"\|(---\|)+", md[1]), md[1]
body = md[2:]
assert len(body) == 8, body
for line, r in zip(body, rows):
    f = [x.strip() for x in line.strip("|").split("|")]
    assert (f[0], f[1], f[2]) == (r["checkpoint"].rsplit("/", 1)[1], r["planner"], r["objective"]), (f, r)
    assert f[5] == "%.3f ± %.3f" % (float(r["success"]), float(r["success_se"])), (f[5], r)
    assert f[6] == "%.3f ± %.3f" % (float(r["end_dist"]), float(r["end_dist_se"])), (f[6], r)
EOF

# ---- re-run: every cell skipped, no episode run, tables unchanged
sums() { (cd "$T/$1" && find . -name 'episodes.r*.jsonl' | sort | xargs md5sum; md5sum sweep.csv sweep.md); }
before=$(sums a)
$MPI -n 2 "$JWM" sweep "${ARGS[@]}" --out "$T/a" > "$T/a2.log" 2>&1 || fail "re-run: $(tail -3 "$T/a2.log")"
[ "$(grep -c 'finished earlier (3 episodes), skipped' "$T/a2.log")" = $CELLS ] && ok "re-run skipped all $CELLS cells" \
  || fail "re-run did not skip every cell: $(grep sweep: "$T/a2.log")"
[ "$before" = "$(sums a)" ] && ok "re-run left records and tables byte-identical" || fail "re-run changed files"

# ---- kill -9 half-way (np 2), resume on 3 ranks: the same table and per-episode results
$MPI -n 2 "$JWM" sweep "${ARGS[@]}" --out "$T/k" > "$T/k1.log" 2>&1 &
BG=$!
for _ in $(seq 1 600); do [ "$(records k)" -ge 6 ] && break; sleep 0.05; done
kill -9 $BG; wait $BG 2>/dev/null; BG=
# kill -9 of mpirun does not stop its ranks at once: they may write records after it. Kill them and wait until
# none is left, so the count below is what the resumed sweep finds (a rank finishing a cell late made it 2 vs 3)
for _ in $(seq 1 200); do
  pkill -9 -f -- "--out $T/k" 2> /dev/null || break
  sleep 0.05
done
n=$(records k)
[ "$n" -lt $((CELLS * 3)) ] || fail "the sweep finished before it could be killed ($n records)"
[ -f "$T/k/sweep.csv" ] && fail "a killed sweep left a sweep.csv"
# the cells whose 3 records were complete at the kill (the wait above guarantees at least 2: cells run in turn)
finished=0
for d in "$T"/k/epoch-*/*/; do [ "$(cat "$d"episodes.r*.jsonl 2>/dev/null | wc -l)" -ge 3 ] && finished=$((finished + 1)); done
$MPI -n 3 "$JWM" sweep "${ARGS[@]}" --out "$T/k" > "$T/k2.log" 2>&1 || fail "resumed sweep: $(tail -3 "$T/k2.log")"
[ "$(table a)" = "$(table k)" ] && ok "killed after $n of $((CELLS * 3)) episodes; resumed on 3 ranks to the same table" \
  || fail "resumed table differs: $(diff <(table a) <(table k))"
[ "$(stable_cells a)" = "$(stable_cells k)" ] || fail "per-episode results differ: $(diff <(stable_cells a) <(stable_cells k) | head)"
grep -c 'finished earlier' "$T/k2.log" > "$T/k2.skipped"
[ "$finished" -ge 1 ] || fail "no cell had finished before the kill ($n records): the test did not test resumption"
[ "$(cat "$T/k2.skipped")" = "$finished" ] && ok "resume skipped the $finished cells finished before the kill" \
  || fail "resume skipped $(cat "$T/k2.skipped") cells, $finished had finished before the kill: $(grep sweep: "$T/k2.log")"

# ---- a result belongs to its checkpoint (issue 21, class 1), by content, not by name:
# jwm eval --out D for checkpoint X, then Y (same architecture): refused, D unchanged (before: 0 episodes run and
# X's numbers reported as Y's); the same content under another name: accepted, nothing re-run
EV=(--set env=wall --set episodes=2 --set samples=24 --set elites=4 --set iterations=3 --set max_steps=60 --no-progress)
"$JWM" eval --checkpoint "$T/run/checkpoints/epoch-0001" --out "$T/ev" "${EV[@]}" > /dev/null 2> "$T/ev1.err" \
  || fail "eval X: $(cat "$T/ev1.err")"
before=$(cd "$T/ev" && md5sum *)
"$JWM" eval --checkpoint "$T/run/checkpoints/epoch-0002" --out "$T/ev" "${EV[@]}" > /dev/null 2> "$T/ev2.err" \
  && fail "eval --out of checkpoint X accepted checkpoint Y"
[ "$(wc -l < "$T/ev2.err")" = 1 ] && grep -q 'eval_config.json: this directory holds results of another evaluation: checkpoint was "' \
  "$T/ev2.err" && ok "eval X then Y into one --out: $(cat "$T/ev2.err")" || fail "eval X then Y: $(cat "$T/ev2.err")"
[ "$before" = "$(cd "$T/ev" && md5sum *)" ] || fail "the refused eval changed --out"
cp -a "$T/run/checkpoints/epoch-0001" "$T/renamed"
"$JWM" eval --checkpoint "$T/renamed" --out "$T/ev" "${EV[@]}" > /dev/null 2> "$T/ev3.err" \
  && [ "$before" = "$(cd "$T/ev" && md5sum *)" ] && ok "X under another name: its finished results, nothing re-run" \
  || fail "X under another name: $(cat "$T/ev3.err")"
# records whose eval_config.json is gone cannot be attributed: refused
mkdir -p "$T/orphan" && cp "$T"/ev/episodes.r*.jsonl "$T/orphan/"
"$JWM" eval --checkpoint "$T/run/checkpoints/epoch-0002" --out "$T/orphan" "${EV[@]}" > /dev/null 2> "$T/ev4.err" \
  && fail "records without eval_config.json accepted"
grep -q "holds episode records but no eval_config.json" "$T/ev4.err" || fail "orphan records: $(cat "$T/ev4.err")"

# jwm sweep over two runs' latest ('runs/*/checkpoints/latest': one basename): distinct cells, each its own
# checkpoint's results (before: the second cell was 'finished earlier, skipped' with the first run's numbers)
"$JWM" train --config "$CFG" --set data.cache="$T/cache.h5" --set predictor.depth=1 --set training.seed=7 \
  --set optimization.epochs=1 --set optimization.iterations_per_epoch=2 --set optimization.global_batch=2 \
  --set training.val_every=0 --run-dir "$T/run2" --quiet > "$T/train2.log" 2>&1 || fail "train run2: $(tail -3 "$T/train2.log")"
LA=(--checkpoints "$T/run*/checkpoints/latest" --set env=wall --set episodes=2 --set samples=24 --set elites=4
    --set iterations=3 --set max_steps=60)
"$JWM" sweep "${LA[@]}" --out "$T/la" > "$T/la.log" 2>&1 || fail "sweep of two latest: $(tail -3 "$T/la.log")"
c1=$(ls -d "$T"/la/*run_checkpoints_latest 2>/dev/null | wc -l) c2=$(ls -d "$T"/la/*run2_checkpoints_latest 2>/dev/null | wc -l)
[ "$c1" = 1 ] && [ "$c2" = 1 ] && [ ! -e "$T/la/latest" ] && ok "two runs' latest: two cell directories" \
  || fail "two runs' latest: cells $(ls "$T/la")"
grep -q "finished earlier" "$T/la.log" && fail "a fresh sweep of two checkpoints skipped a cell: $(grep sweep: "$T/la.log")"
[ "$(cat "$T"/la/*/*/episodes.r*.jsonl | wc -l)" = 4 ] || fail "two runs' latest: expected 2 x 2 episode records"
# run2's latest now names another checkpoint (as after more training): the re-run refuses that cell rather than
# report the old one
"$JWM" train --config "$CFG" --set data.cache="$T/cache.h5" --set predictor.depth=1 --set training.seed=8 \
  --set optimization.epochs=1 --set optimization.iterations_per_epoch=2 --set optimization.global_batch=2 \
  --set training.val_every=0 --run-dir "$T/run3" --quiet > /dev/null 2>&1 || fail "train run3"
rm "$T/run2/checkpoints/latest" && ln -s "$T/run3/checkpoints/epoch-0001" "$T/run2/checkpoints/latest"
"$JWM" sweep "${LA[@]}" --out "$T/la" > "$T/la2.log" 2>&1 && fail "sweep re-run on a moved latest exited 0"
grep -q "this directory holds results of another evaluation: checkpoint was" "$T/la2.log" \
  && ok "moved latest: $(grep 'jwm: error' "$T/la2.log")" || fail "moved latest: $(tail -2 "$T/la2.log")"

# ---- bad input: one line, non-zero exit, before any episode runs
bad() {
  "$JWM" sweep "$@" --set episodes=1 --out "$T/bad" > /dev/null 2> "$T/err.txt" && fail "accepted $*"
  [ "$(wc -l < "$T/err.txt")" = 1 ] || fail "$*: expected one error line: $(cat "$T/err.txt")"
  [ -z "$(records bad)" ] || [ "$(records bad)" = 0 ] || fail "$*: ran episodes before failing"
}
bad --checkpoints "$T/run/checkpoints/epoch-*" --planners cem,ngopt
grep -q "ngopt" "$T/err.txt" || fail "unknown planner: $(cat "$T/err.txt")"
bad --checkpoints "$T/run/checkpoints/epoch-*" --objectives L2,L3
grep -q "L3" "$T/err.txt" || fail "unknown objective: $(cat "$T/err.txt")"
bad --checkpoints "$T/none-*"
grep -q "no checkpoint directory matches" "$T/err.txt" || fail "no checkpoints: $(cat "$T/err.txt")"
bad --checkpoints "$T/run/checkpoints/epoch-*" --set window=9
grep -q "window" "$T/err.txt" || fail "window too wide: $(cat "$T/err.txt")"
ok "bad input: $(cat "$T/err.txt")"

echo "$fails failure(s)"
[ "$fails" = 0 ]
