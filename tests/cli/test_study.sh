#!/usr/bin/env bash
# test_study.sh — `jwm study` end to end on the tiny study (tests/cli/study_tiny.sh: 2 axes x 2 values x 2 seeds,
# 4 trainings under mpirun, 8 evaluations of 2 episodes):
#  * study.csv has one row per grid point and seed with the records' numbers; findings.md a section per axis; a
#    bar chart PNG per axis; study.json the spec hash;
#  * killed (SIGKILL of the runner and its children) at several moments — the first training just started, twice at
#    a random moment — a training killed between its two epoch checkpoints (the trainer's crash hook), and stopped
#    once by SIGTERM (forwarded to the child), then re-run: the same study.csv, byte for byte, as the uninterrupted
#    study, the killed training resumed from epoch-0001; an evaluation that lost its last record resumes from the
#    others, to the same study.csv;
#  * re-run finished: trains and evaluates nothing (its count line), every file byte-identical;
#  * bad input refused before anything trains, one line naming the key: unknown axis key, empty axis, a value the
#    config checks refuse, duplicate seeds, an unknown spec key; an --out made by another spec.
# Usage: bash test_study.sh <path-to-jwm> <source-dir>
set -u
JWM=$(realpath "$1")
SRC=$(realpath "$2")
. "$SRC/tests/cli/cli_test_lib.sh" study
need_mpirun
BG=
CLI_CLEANUP='[ -n "$BG" ] && kill -9 -- -$BG 2>/dev/null'
. "$SRC/tests/cli/study_tiny.sh"
SPEC=$(study_tiny_spec "$T") || { echo "$SPEC"; exit 1; }
LAUNCH=(--launcher "mpirun --oversubscribe -np {ranks}")

# ---- the whole study, uninterrupted
"$JWM" study --spec "$SPEC" --out "$T/a" "${LAUNCH[@]}" > "$T/a.out" 2> "$T/a.log" || fail "study: $(tail -3 "$T/a.log")"
grep -q "study: trained 4 cell(s), ran 8 evaluation(s)" "$T/a.log" && ok "4 cells trained, 8 evaluations" \
  || fail "expected 4 trainings and 8 evaluations: $(grep study: "$T/a.log")"
$PY - "$T/a" <<'EOF' && ok "study.csv: 8 rows, the records' numbers; findings.md, 2 charts, study.json" || fail "outputs of $T/a"
import csv, glob, json, math, os, sys
d = sys.argv[1]
rows = list(csv.DictReader(open(d + "/study.csv")))
assert list(rows[0].keys()) == ["point", "cell", "predictor.depth", "eval.objective", "seed", "eval_seed", "episodes",
                                "success", "success_se", "end_dist", "end_dist_se"], rows[0].keys()
assert len(rows) == 8, len(rows)
grid = [(r["predictor.depth"], r["eval.objective"], r["seed"]) for r in rows]
assert grid == [(dp, ob, s) for dp in "12" for ob in ("L2", "L1") for s in "12"], grid
# an eval-key axis shares its cells: the two objectives of one depth and seed evaluate one training
cells = {(r["predictor.depth"], r["seed"]): r["cell"] for r in rows if r["eval.objective"] == "L2"}
for r in rows:
    assert r["cell"] == cells[(r["predictor.depth"], r["seed"])], r
assert len(set(cells.values())) == 4
assert len(glob.glob(d + "/runs/*/checkpoints/epoch-0002")) == 4
for r in rows:
    ed = "%s/evals/p%04d-s%s-e1" % (d, int(r["point"]), r["seed"])
    recs = {}
    for f in glob.glob(ed + "/episodes.r*.jsonl"):
        for line in open(f):
            j = json.loads(line)
            recs[j["episode"]] = j
    assert sorted(recs) == [0, 1], (ed, sorted(recs))
    cfg = json.load(open(ed + "/eval_config.json"))
    assert (cfg["objective"], cfg["episodes"], cfg["seed"]) == (r["eval.objective"], 2, 1), (ed, cfg)
    dist = [recs[e]["final_dist"] for e in (0, 1)]
    m = sum(dist) / 2
    se = math.sqrt(sum((x - m) ** 2 for x in dist) / 1 / 2)
    assert abs(float(r["end_dist"]) - m) <= 5.1e-7 and abs(float(r["end_dist_se"]) - se) <= 5.1e-7, (r, m, se)
    assert abs(float(r["success"]) - sum(float(recs[e]["success"]) for e in (0, 1)) / 2) <= 5.1e-7, r
md = open(d + "/findings.md").read()
assert "## predictor.depth" in md and "## eval.objective" in md and "Paper: deeper predictors plan better" in md, md
assert "| 1 (baseline) | 2 |" in md and "| L2 (baseline) | 2 |" in md, md
for png in ("predictor_depth.png", "eval_objective.png"):
    b = open(d + "/" + png, "rb").read()
    assert b[:8] == b"\x89PNG\r\n\x1a\n" and len(b) > 1000, png
j = json.load(open(d + "/study.json"))
assert j["format"] == "jwm-study" and len(j["spec_hash"]) == 64 and j["cells"] == 4, j
EOF

# ---- killed at several moments, then re-run: byte-identical study.csv
runs() { compgen -G "$T/k/runs/*/$1" | wc -l; }
# start_k: the runner in its own session (its children are its process group)
start_k() { setsid "$JWM" study --spec "$SPEC" --out "$T/k" "${LAUNCH[@]}" >> "$T/k.out" 2>> "$T/k.log" & BG=$!; }
gone() { for _ in $(seq 1 200); do pgrep -g "$1" > /dev/null || return 0; sleep 0.05; done; return 1; }
kill_group() {  # kill_group WHAT: SIGKILL the runner and every child
  kill -0 $BG 2> /dev/null || fail "the study ended before '$1'"
  kill -9 -- -$BG 2> /dev/null
  wait $BG 2> /dev/null
  gone $BG || fail "processes of the killed study are left: $(pgrep -g $BG -a)"
  BG=
  echo "killed ($1): $(runs checkpoints/epoch-0002) cells trained, $(cat "$T"/k/evals/*/episodes.r*.jsonl 2> /dev/null | wc -l) episode records"
}
# 1. as soon as the first training has claimed its run directory (before its first checkpoint)
start_k
for _ in $(seq 1 3000); do [ "$(runs run.json)" -ge 1 ] && break; sleep 0.01; done
kill_group "the first training started"
# 2. a training killed between its two epoch checkpoints (the trainer's crash hook: SIGKILL while it writes
#    epoch-0002 of the first cell it trains, after epoch-0001 is complete); the runner reports the failed child
JWM_TRAIN_CRASH_IN_CHECKPOINT=epoch-0002 "$JWM" study --spec "$SPEC" --out "$T/k" "${LAUNCH[@]}" >> "$T/k.out" 2> "$T/crash.log" \
  && fail "a training killed in its checkpoint: the study exited 0"
[ "$(wc -l < "$T/crash.log")" -ge 1 ] && tail -1 "$T/crash.log" | grep -q "failed (signal 9\|failed (exit" \
  && ok "training killed mid-checkpoint: $(tail -1 "$T/crash.log" | cut -c1-160)" || fail "crash: $(tail -2 "$T/crash.log")"
cat "$T/crash.log" >> "$T/k.log"
# 3. at a random moment, twice (training or evaluation, whatever is running then)
for d in 2.$((RANDOM % 10)) 5.$((RANDOM % 10)); do
  start_k
  sleep "$d"
  kill_group "after ${d} s"
done
# 4. SIGTERM of the runner alone: passed to the running child, which stops (a training checkpoints); the runner
#    says so in one line and exits 0 (as jwm train does), leaving no process behind
#    The signal is sent once this runner has started a cell (its first "study: cell/evaluation ...: <action>" line,
#    printed after it armed its stop signals): the run.json count is already >= 3 from the runs killed above, and a
#    signal before the runner arms ends it like any process (exit 143), which is not the case under test.
n0=$(wc -l < "$T/k.log")
start_k
for _ in $(seq 1 3000); do
  tail -n +$((n0 + 1)) "$T/k.log" | grep -qE '^study: (cell|evaluation) .*: (training|resuming|evaluating)' && break
  sleep 0.01
done
kill -TERM $BG
wait $BG
rc=$?
gone $BG && ok "SIGTERM: the runner stopped its child and exited $rc: $(tail -1 "$T/k.log" | cut -c1-160)" \
  || fail "SIGTERM left processes: $(pgrep -g $BG -a)"
[ $rc = 0 ] && tail -1 "$T/k.log" | grep -q "^study: stopped by signal 15 during .*: re-run the same command to resume" || fail "SIGTERM: exit $rc, $(tail -1 "$T/k.log")"
BG=
[ -f "$T/k/study.csv" ] && fail "an interrupted study wrote study.csv"
"$JWM" study --spec "$SPEC" --out "$T/k" "${LAUNCH[@]}" > "$T/k2.out" 2> "$T/k2.log" || fail "resumed study: $(tail -3 "$T/k2.log")"
cmp -s "$T/a/study.csv" "$T/k/study.csv" && ok "killed 4 times, stopped once, resumed: study.csv byte-identical" \
  || fail "resumed study.csv differs: $(diff "$T/a/study.csv" "$T/k/study.csv")"
cmp -s "$T/a/findings.md" "$T/k/findings.md" || fail "findings.md differs after the kills"
grep -q "resuming from epoch-0001" "$T/k.log" "$T/k2.log" && ok "the training killed mid-checkpoint resumed from epoch-0001" \
  || fail "no training resumed from epoch-0001: $(grep -h 'study: cell' "$T/k.log" "$T/k2.log" | sort | uniq -c)"
# 5. a half-evaluated cell: an evaluation whose second record is lost (as when killed during that episode) resumes
#    from the first and gives the same table
ed=$(ls -d "$T"/k/evals/p0003-s2-e1)
for f in "$ed"/episodes.r*.jsonl; do head -n 1 "$f" > "$f.t" && mv "$f.t" "$f"; done
"$JWM" study --spec "$SPEC" --out "$T/k" "${LAUNCH[@]}" > /dev/null 2> "$T/k3.log" || fail "study after a lost record: $(tail -3 "$T/k3.log")"
grep -q "p0003-s2-e1.*resuming, 1 of 2 episodes were done" "$T/k3.log" && grep -q "trained 0 cell(s), ran 1 evaluation(s)" "$T/k3.log" \
  && ok "half-evaluated cell: resumed from its record, nothing else run" || fail "half-evaluated: $(grep study: "$T/k3.log")"
cmp -s "$T/a/study.csv" "$T/k/study.csv" && ok "study.csv byte-identical after the evaluation resumed" \
  || fail "study.csv differs after the evaluation resumed: $(diff "$T/a/study.csv" "$T/k/study.csv")"

# ---- re-run finished: nothing trained or evaluated, files unchanged
sums() { (cd "$T/a" && find . -type f ! -path './logs/*' | sort | xargs md5sum); }
before=$(sums)
"$JWM" study --spec "$SPEC" --out "$T/a" "${LAUNCH[@]}" > /dev/null 2> "$T/a2.log" || fail "re-run: $(tail -3 "$T/a2.log")"
grep -q "study: trained 0 cell(s), ran 0 evaluation(s)" "$T/a2.log" && [ "$(grep -c 'earlier.*skipped' "$T/a2.log")" = 12 ] \
  && ok "re-run finished: 4 cells and 8 evaluations skipped, nothing run" || fail "re-run did work: $(grep study: "$T/a2.log")"
[ "$before" = "$(sums)" ] && ok "re-run left every file byte-identical" || fail "re-run changed files"
[ -z "$(find "$T/a/logs" -newer "$T/a/study.json" -name '*.log' -newer "$T/a2.log")" ] || fail "re-run started a child"

# ---- bad input: one line naming the key, non-zero exit, nothing trained (no runs/ directory)
bad() {  # bad NAME SED-EXPRESSION EXPECTED-TEXT
  sed -e "$2" "$SPEC" > "$T/$1.yaml"
  "$JWM" study --spec "$T/$1.yaml" --out "$T/bad-$1" > /dev/null 2> "$T/err.txt" && { fail "$1: accepted"; return; }
  [ "$(wc -l < "$T/err.txt")" = 1 ] || fail "$1: expected one error line: $(cat "$T/err.txt")"
  grep -q -- "$3" "$T/err.txt" && ok "$1: $(cat "$T/err.txt")" || fail "$1: expected '$3': $(cat "$T/err.txt")"
  [ -e "$T/bad-$1" ] && fail "$1: created --out before refusing"
}
bad unknown_key 's/key: predictor.depth/key: predictor.deptth/' "deptth"
bad unknown_section 's/key: predictor.depth/key: predicter.depth/' "predicter"
bad empty_axis 's/values: \[1, 2\]/values: []/' "axis 'predictor.depth': values: expected a non-empty list"
bad bad_value 's/values: \[1, 2\]/values: [1, -2]/; s/paper_best: 2/paper_best: -2/' "depth"
bad bad_eval_value 's/values: \[L2, L1\]/values: [L2, L3]/' "L3"
bad duplicate_seeds 's/^seeds: \[1, 2\]/seeds: [1, 2, 1]/' "seed 1 appears twice"
bad negative_seed 's/^seeds: \[1, 2\]/seeds: [1, -1]/' "seed '-1': expected a non-negative decimal integer"
bad spec_key 's/^seeds:/sedes:/' "unknown key 'sedes'"
bad seed_axis 's/key: predictor.depth/key: training.seed/' "training seeds are the spec's 'seeds'"
# another spec into a's directory: refused, nothing changed
sed -e 's/^seeds: \[1, 2\]/seeds: [1, 3]/' "$SPEC" > "$T/other.yaml"
"$JWM" study --spec "$T/other.yaml" --out "$T/a" > /dev/null 2> "$T/err.txt" && fail "--out of another spec accepted"
[ "$(wc -l < "$T/err.txt")" = 1 ] && grep -q "holds the study of another spec" "$T/err.txt" \
  && ok "another spec's --out: $(cat "$T/err.txt")" || fail "another spec's --out: $(cat "$T/err.txt")"
[ "$before" = "$(sums)" ] || fail "the refused spec changed --out"
# the same content reformatted (comments, order of the set mapping): the same study, accepted
{ echo "# a comment"; cat "$SPEC"; } > "$T/same.yaml"
"$JWM" study --spec "$T/same.yaml" --out "$T/a" > /dev/null 2> "$T/err.txt" && ok "the same spec with a comment: accepted" \
  || fail "the same spec with a comment refused: $(cat "$T/err.txt")"
# --cell out of range: one line naming --cell, nothing written
for v in 4 -2 1.5 99999999999999999999; do
  "$JWM" study --spec "$SPEC" --out "$T/cellbad" --cell "$v" > /dev/null 2> "$T/err.txt" && fail "--cell $v accepted"
  [ "$(wc -l < "$T/err.txt")" = 1 ] && grep -q -- "--cell" "$T/err.txt" && [ ! -e "$T/cellbad" ] \
    || fail "--cell $v: $(cat "$T/err.txt")"
done
ok "--cell out of range: $(cat "$T/err.txt" | cut -c1-120)"
mkdir -p "$T/user" && touch "$T/user/notes.txt"
"$JWM" study --spec "$SPEC" --out "$T/user" > /dev/null 2> "$T/err.txt" && fail "a non-empty user directory accepted"
grep -q "not empty and has no study.json" "$T/err.txt" || fail "user directory: $(cat "$T/err.txt")"

# ---- the shipped specs (configs/studies/) pass every check, against a small cache of their 2x2 token grid under
# each cache name they use (validation only: --count trains nothing)
mkdir -p "$T/specs"
"$JWM" cache --data "$T/wall.h5" --out "$T/specs/g2.h5" --encoder pyramid --grid 2 --quiet > /dev/null 2>&1 || fail "grid-2 cache"
for f in "$SRC"/configs/studies/*.yaml; do
  for c in $(sed -n 's/^  data.cache: *//p; s/^  cache: *\([^ #]*\).*/\1/p; s/^ *values: \[\(wall_pyramid[^]]*\)\]/\1/p' "$f" "$SRC/configs/train/wall_cpu.yaml" \
             | tr ',' '\n'); do
    ln -sf "$T/specs/g2.h5" "$T/specs/$c"
  done
  n=$(cd "$T/specs" && ln -sfn "$SRC/configs" configs && "$JWM" study --spec "configs/studies/$(basename "$f")" --count 2> "$T/err.txt")
  [ -n "$n" ] && [ "$n" -ge 3 ] && ok "$(basename "$f"): $n cells" || fail "$(basename "$f"): $(cat "$T/err.txt")"
done
[ "$(ls "$SRC"/configs/studies/*.yaml | wc -l)" -ge 7 ] || fail "expected a spec per finding 1-7 in configs/studies/"

echo "$fails failure(s)"
[ "$fails" = 0 ]
