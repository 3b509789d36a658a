#!/usr/bin/env bash
# test_landscape.sh — `jwm landscape` end to end: the oracle panel alone, and with a tiny trained checkpoint the
# learned panel (a finite cost on every free cell, a third panel in the PNG, its figures in landscape.json); an
# episode's start is recorded; bad input (a goal inside the wall, a lattice step out of range, another task, --out
# naming the checkpoint, a missing checkpoint) is one line, a non-zero exit and no output.
# Usage: bash test_landscape.sh <path-to-jwm> <source-dir>
set -u
JWM=$1
SRC=$2
. "$SRC/tests/cli/cli_test_lib.sh" landscape

# PNG width and height from its IHDR chunk
png_size() {
  $PY -c 'import struct, sys
d = open(sys.argv[1], "rb").read(24)
assert d[:8] == b"\x89PNG\r\n\x1a\n", "not a PNG"
print("%d %d" % struct.unpack(">II", d[16:24]))' "$1"
}

# ---- the oracle alone: CSV, PNG, JSON; the minimum at the goal
"$JWM" landscape --out "$T/o" --goal 50,10 --step 2 > "$T/o.log" 2>&1 || fail "oracle landscape: $(cat "$T/o.log")"
$PY - "$T/o" <<'EOF' && ok "oracle: CSV on the 2-px lattice, minimum at the goal" || fail "oracle outputs: $(cat "$T/o.log")"
import csv, json, math, sys
rows = list(csv.DictReader(open(sys.argv[1] + "/landscape.csv")))
assert list(rows[0].keys()) == ["x", "y", "free", "geodesic", "oracle_cost", "model_cost", "model_embed_cost"], rows[0]
assert len(rows) == 28 * 28, len(rows)  # x, y = 5, 7, ..., 59
free = [r for r in rows if r["free"] == "1"]
assert all(math.isfinite(float(r["oracle_cost"])) and r["model_cost"] == "nan" for r in free)
assert all(r["oracle_cost"] == "nan" for r in rows if r["free"] == "0")
best = min(free, key=lambda r: float(r["oracle_cost"]))
assert abs(float(best["x"]) - 50) <= 2 and abs(float(best["y"]) - 10) <= 2, best  # within one lattice cell
j = json.load(open(sys.argv[1] + "/landscape.json"))
assert j["goal"] == [50, 10] and "start" not in j and "model" not in j, j
assert 0 < j["oracle"]["spearman_vs_geodesic"] <= 1, j
EOF
read -r w2 h2 <<< "$(png_size "$T/o/landscape.png")" || fail "oracle PNG"

# ---- a tiny checkpoint (depth 1, 4 steps: the shared stopped run, latest -> step-00000004): the learned panel
. "$SRC/tests/cli/wall_cache.sh"
wall_stopped_run "$T"
CK="$T/run/checkpoints/latest"
"$JWM" landscape --checkpoint "$CK" --out "$T/m" --episode 3 --step 2 > "$T/m.log" 2>&1 \
  || fail "landscape --checkpoint: $(cat "$T/m.log")"
grep -q "; learned " "$T/m.log" || fail "no learned figure on stdout: $(cat "$T/m.log")"
$PY - "$T/m" <<'EOF' && ok "learned panel: finite costs on every free cell, figures in landscape.json" || fail "learned outputs"
import csv, json, math, sys
rows = list(csv.DictReader(open(sys.argv[1] + "/landscape.csv")))
free = [r for r in rows if r["free"] == "1"]
for k in ("oracle_cost", "model_cost", "model_embed_cost"):
    assert all(math.isfinite(float(r[k])) for r in free), k
# a predictor's one-step output is not its input: the two learned columns differ somewhere
assert any(r["model_cost"] != r["model_embed_cost"] for r in free)
j = json.load(open(sys.argv[1] + "/landscape.json"))
assert j["episode"] == 3 and len(j["start"]) == 2 and j["seed"] == 1, j
assert -1 <= j["model"]["spearman_vs_geodesic"] <= 1 and len(j["model"]["checkpoint"]) == 16, j["model"]
assert j["model"]["model"].startswith("predictor("), j["model"]
EOF
read -r w3 h3 <<< "$(png_size "$T/m/landscape.png")" || fail "learned PNG"
[ "$h3" = "$h2" ] && [ "$w3" -gt $((w2 + 300)) ] && ok "PNG: a third panel beside the two (${w2}x$h2 -> ${w3}x$h3)" \
  || fail "PNG sizes: oracle ${w2}x$h2, with the model ${w3}x$h3"

# ---- bad input: one line, non-zero exit, nothing written
bad() {  # bad <what> <args...>
  local what=$1
  shift
  rm -rf "$T/bad"
  if "$JWM" landscape "$@" 2> "$T/err.txt" > /dev/null; then fail "accepted $what"; return; fi
  [ "$(wc -l < "$T/err.txt")" -eq 1 ] || { fail "$what: expected one error line, got: $(cat "$T/err.txt")"; return; }
  [ -e "$T/bad/landscape.csv" ] || [ -e "$T/bad/landscape.png" ] || [ -e "$T/bad/landscape.json" ] \
    && { fail "$what: left output"; return; }
  ok "$what: $(cat "$T/err.txt")"
}
bad "a goal inside the wall" --out "$T/bad" --goal 32,10
bad "a goal with one value" --out "$T/bad" --goal 30
bad "a lattice step of 0.1" --out "$T/bad" --step 0.1
bad "a non-finite step" --out "$T/bad" --step nan
bad "another task" --out "$T/bad" --set env=pointmaze
bad "a missing checkpoint" --out "$T/bad" --checkpoint "$T/nowhere"
bad "--out inside the checkpoint" --out "$CK/ls" --checkpoint "$CK"
grep -q "goal (32, 10)" <("$JWM" landscape --out "$T/bad" --goal 32,10 2>&1) || fail "the goal message does not name the goal"
[ -e "$CK/ls" ] && fail "wrote into the checkpoint"

[ "$fails" = 0 ] && echo PASS || { echo "FAIL: $fails"; exit 1; }
