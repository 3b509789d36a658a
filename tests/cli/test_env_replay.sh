#!/usr/bin/env bash
# test_env_replay.sh — `jwm env-replay`: exact Wall states for a hand-computed action sequence, MP4 and PNG
# frames, every registered environment replays from its seeded start, and bad input (missing CSV, wrong
# action width, wrong state width) fails with one line, a non-zero exit and no output file.
# Usage: bash test_env_replay.sh <path-to-jwm> <source-dir>
set -u
JWM=$1
PY=/usr/bin/python3
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
fail() { echo "FAIL: $*"; exit 1; }

# Wall from (20, 20): p + 2a with a = (1, 0) three times → x = 22, 24, 26 (free space, no wall hit);
# then a = (1.5, 0) reaches 29 = the wall's left face below the door → pushed back to (28.5, 20.5).
printf 'ax,ay\n1,0\n1,0\n1,0\n1.5,0\n' > "$T/wall.csv"
"$JWM" env-replay --env wall --init-state "20,20" --actions "$T/wall.csv" --out "$T/states.csv" \
  --frames "$T/wall.mp4" --frames-dir "$T/frames" || fail "wall replay failed"
expected=$'t,s0,s1\n0,20,20\n1,22,20\n2,24,20\n3,26,20\n4,28.5,20.5'
[ "$(cat "$T/states.csv")" == "$expected" ] || fail "wall states: got $(cat "$T/states.csv")"
[ -s "$T/wall.mp4" ] || fail "no mp4 written"
head -c 12 "$T/wall.mp4" | grep -q ftyp || fail "wall.mp4 is not an MP4 container"
# ffprobe (ffmpeg, scripts/install-deps.sh) is required: without it the frame count would go unchecked.
command -v ffprobe > /dev/null || fail "ffprobe missing (apt-get install ffmpeg): cannot count the MP4's frames"
n=$(ffprobe -v error -count_frames -select_streams v:0 -show_entries stream=nb_read_frames -of csv=p=0 "$T/wall.mp4")
[ "$n" == "5" ] || fail "mp4 has $n frames, expected 5"
[ "$(ls "$T/frames" | wc -l)" -eq 5 ] || fail "expected 5 PNGs, got $(ls "$T/frames")"
[ -f "$T/frames/frame_000004.png" ] || fail "missing frame_000004.png"
ls "$T" | grep -q partial && fail "temporary files left: $(ls "$T")"

# Every environment in the registry replays from its seeded start (action width per env).
for spec in wall:2 pointmaze:2 pusht:2 tabletop:7; do
  env=${spec%%:*}; width=${spec##*:}
  row=$(printf '0.1%.0s,' $(seq "$width")); row=${row%,}
  printf '%s\n%s\n%s\n' "$row" "$row" "$row" > "$T/a_$env.csv"
  if ! "$JWM" env-replay --env "$env" --seed 3 --actions "$T/a_$env.csv" --out "$T/s_$env.csv" \
      --frames-dir "$T/f_$env" --render-size 32 2> "$T/err_$env.txt"; then
    fail "$env replay failed: $(cat "$T/err_$env.txt")"
  fi
  [ "$(wc -l < "$T/s_$env.csv")" -eq 5 ] || fail "$env: expected header + 4 state rows"
  [ "$(ls "$T/f_$env" | wc -l)" -eq 4 ] || fail "$env: expected 4 frames"
  # Same seed and actions → same states (determinism through the CLI).
  "$JWM" env-replay --env "$env" --seed 3 --actions "$T/a_$env.csv" --out "$T/s2_$env.csv" || fail "$env rerun"
  cmp -s "$T/s_$env.csv" "$T/s2_$env.csv" || fail "$env: replay not deterministic"
done

# Bad input → one-line error, non-zero exit, no output.
check_bad() {
  local what=$1; shift
  rm -f "$T/bad.csv"
  if "$JWM" env-replay "$@" --out "$T/bad.csv" > "$T/o.txt" 2> "$T/e.txt"; then fail "$what: succeeded"; fi
  [ "$(wc -l < "$T/e.txt")" -eq 1 ] || fail "$what: expected one error line, got: $(cat "$T/e.txt")"
  [ -e "$T/bad.csv" ] && fail "$what: left an output file"
  ls "$T" | grep -q "bad.csv.partial" && fail "$what: left a partial file"
  return 0
}
check_bad "missing CSV" --env wall --init-state "20,30" --actions "$T/does_not_exist.csv"
grep -q "does_not_exist.csv" "$T/e.txt" || fail "missing-CSV error does not name the file"
printf '1,0\n1,0,0\n' > "$T/wide.csv"
check_bad "wrong action width" --env wall --init-state "20,30" --actions "$T/wide.csv" --frames "$T/bad.mp4"
grep -q "wide.csv:2" "$T/e.txt" || fail "wrong-width error does not name file:line: $(cat "$T/e.txt")"
[ -e "$T/bad.mp4" ] && fail "wrong width: left an mp4"
check_bad "wrong state width" --env wall --init-state "20,30,1" --actions "$T/wall.csv"
check_bad "not a number" --env wall --init-state "20,abc" --actions "$T/wall.csv"
check_bad "unknown env" --env nope --seed 1 --actions "$T/wall.csv"
printf '' > "$T/empty.csv"
check_bad "empty CSV" --env wall --seed 1 --actions "$T/empty.csv"
# Environments validate actions and states at their API (before: Chipmunk aborted on 1e308 leaving an
# empty .partial; Wall wrote NaN states; start states inside a wall were accepted).
# A far target a planner may propose (CMA-ES proposed 11.3 on Push-T) is simulated as the reference does, unclipped.
printf '11.3,-11.3\n0,0\n' > "$T/far.csv"
if "$JWM" env-replay --env pusht --seed 1 --actions "$T/far.csv" --out "$T/far_states.csv" 2> "$T/e.txt"; then
  "$PY" -c 'import csv, math, sys; r = list(csv.reader(open(sys.argv[1])))[1:]; assert len(r) == 3 and all(math.isfinite(float(x)) for row in r for x in row) and float(r[1][1]) > 512, r' "$T/far_states.csv" \
    || fail "pusht far target: states $(cat "$T/far_states.csv")"
else
  fail "pusht far target (11.3) refused: $(cat "$T/e.txt")"
fi
printf '1e308,0\n' > "$T/huge.csv"
check_bad "pusht action 1e308" --env pusht --seed 1 --actions "$T/huge.csv"
grep -q "out of range" "$T/e.txt" || fail "pusht 1e308: error does not say out of range: $(cat "$T/e.txt")"
check_bad "wall action 1e308" --env wall --init-state "20,30" --actions "$T/huge.csv"
check_bad "wall start inside the wall" --env wall --init-state "32,10" --actions "$T/wall.csv"
check_bad "wall start at 1e300" --env wall --init-state "1e300,30" --actions "$T/wall.csv"
printf 'inf,0\n' > "$T/inf.csv"
check_bad "pointmaze action inf" --env pointmaze --seed 1 --actions "$T/inf.csv"
check_bad "pointmaze start inside the block" --env pointmaze --init-state "1.8,1.0,0,0" --actions "$T/wall.csv"
# The output is compared with the actions CSV by file identity (before: --out a.csv overwrote the actions).
cp "$T/wall.csv" "$T/acts.csv"
ln -sf "$T/acts.csv" "$T/acts_link.csv"
for alias in "$T/acts.csv" "$T/./acts.csv" "$T/f_wall/../acts.csv" "$T/acts_link.csv"; do
  if "$JWM" env-replay --env wall --init-state "20,20" --actions "$T/acts.csv" --out "$alias" 2> "$T/e.txt"; then
    fail "--out $alias (the actions CSV) succeeded"
  fi
  grep -q "same file as --actions" "$T/e.txt" || fail "alias $alias: unexpected error $(cat "$T/e.txt")"
done
cmp -s "$T/wall.csv" "$T/acts.csv" || fail "the actions CSV was overwritten through an alias"
mkfifo "$T/fifo.csv"
timeout 20 "$JWM" env-replay --env wall --init-state "20,20" --actions "$T/fifo.csv" --out "$T/ff.csv" 2> "$T/e.txt" \
  && fail "a FIFO as --actions succeeded"
grep -q "FIFO" "$T/e.txt" || fail "FIFO --actions: expected a FIFO error, got: $(cat "$T/e.txt")"
echo "PASS"
