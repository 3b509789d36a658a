#!/usr/bin/env bash
# test_checkpoint_integrity.sh — integrity checking cannot be switched off by deleting a file, and outputs never
# land inside a checkpoint (issue 21 classes 5 and 9). On a small trained run:
#   * without checksums.json, `train --resume`, `eval`, `sweep` and `rollout` refuse the checkpoint in one line
#     and `--trust-unverified` reads it;
#   * a flipped byte in optim.safetensors, an edited trainer_state.json and a NaN in the AdamW moments are each a
#     one-line refusal on --resume that leaves the run directory byte-identical (with checksums.json; and the NaN
#     also without it, under --trust-unverified);
#   * `eval --out ck/sub/..`, `--out ck/results`, `sweep --out run/checkpoints` and `rollout --out ck/p.h5` are
#     refused before any work, and nothing is written into the checkpoint.
# Usage: bash test_checkpoint_integrity.sh <path-to-jwm> <source-dir>
set -u
JWM=$1
SRC=$2
. "$SRC/tests/cli/cli_test_lib.sh" checkpoint_integrity
. "$SRC/tests/cli/wall_cache.sh"
wall_stopped_run "$T"  # $T/run, latest -> step-00000004
EVAL=(--env wall --set episodes=1 --set samples=8 --set elites=2 --set iterations=1 --no-progress)


tree_sum() { (cd "$1" && find . -type f | sort | xargs md5sum); }
# refused <needle> <cmd...>: exit 1 (not a signal, not a hang), one stderr line containing needle (besides the
# warning --trust-unverified prints)
refused() {
  local want=$1; shift
  timeout 120 "$@" > /dev/null 2> "$T/err.all"
  local rc=$?
  grep -v '^jwm: warning: .*no checksums.json: read unverified' "$T/err.all" > "$T/err"
  [ $rc = 1 ] || { fail "$*: exit $rc (expected 1): $(head -3 "$T/err.all")"; return; }
  [ "$(wc -l < "$T/err")" = 1 ] || fail "$*: expected one error line, got: $(cat "$T/err.all")"
  grep -qF -- "$want" "$T/err" && ok "refused: $(cut -c1-160 "$T/err")" || fail "$*: error lacks '$want': $(cat "$T/err.all")"
}
# a copy of the run whose latest checkpoint is spoiled by the command in $2; resume must be refused with $3 and
# leave the copy untouched
resume_refused() {
  local name=$1 spoil=$2 want=$3; shift 3
  rm -rf "$T/$name"; cp -a "$T/run" "$T/$name"
  local ck="$T/$name/checkpoints/step-00000004"
  eval "$spoil"
  local before; before=$(tree_sum "$T/$name")
  refused "$want" "$JWM" train --run-dir "$T/$name" --resume --quiet "$@"
  [ "$(tree_sum "$T/$name")" = "$before" ] || fail "$name: the refused resume changed the run directory"
}
# moment <file> <index> <value>: writes a float32 into adamw.exp_avg[index] of an optim.safetensors in place
moment() {
  $PY - "$@" <<'PY'
import json, struct, sys
p, i, x = sys.argv[1], int(sys.argv[2]), float(sys.argv[3])
with open(p, "r+b") as f:
    n = struct.unpack("<Q", f.read(8))[0]
    h = json.loads(f.read(n))
    f.seek(8 + n + h["adamw.exp_avg"]["data_offsets"][0] + 4 * i)
    f.write(struct.pack("<f", x))
PY
}

# ---- class 5: the optimizer and trainer state are covered, and a missing checksums.json is refused
resume_refused flip 'printf "\x01" | dd of="$ck/optim.safetensors" bs=1 seek=$(( $(stat -c %s "$ck/optim.safetensors") - 2 )) conv=notrunc 2> /dev/null' \
  "optim.safetensors: damaged"
resume_refused state "sed -i 's/\"step_in_epoch\": 1/\"step_in_epoch\": 2/' \"\$ck/trainer_state.json\"" "trainer_state.json: damaged"
resume_refused nan 'moment "$ck/optim.safetensors" 0 nan' "optim.safetensors: damaged"
resume_refused nan_trusted 'moment "$ck/optim.safetensors" 0 nan; rm "$ck/checksums.json"' \
  "AdamW moment 0 is not finite" --trust-unverified
resume_refused unlisted "$PY -c 'import json,sys; p=sys.argv[1]; j=json.load(open(p)); del j[\"files\"][\"optim.safetensors\"]; json.dump(j, open(p, \"w\"))' \"\$ck/checksums.json\"" \
  "checksums.json: does not list optim.safetensors"
resume_refused nosums 'rm "$ck/checksums.json"' "checksums.json: missing"

rm -rf "$T/trusted"; cp -a "$T/run" "$T/trusted"
rm "$T/trusted/checkpoints/step-00000004/checksums.json"
if "$JWM" train --run-dir "$T/trusted" --resume --trust-unverified --quiet > "$T/trusted.log" 2>&1; then
  grep -q "warning: .*no checksums.json: read unverified" "$T/trusted.log" && ok "--resume --trust-unverified: read with a warning" \
    || fail "--trust-unverified: no warning: $(cat "$T/trusted.log")"
  [ "$(readlink "$T/trusted/checkpoints/latest")" = epoch-0002 ] || fail "--trust-unverified resume did not finish"
else
  fail "--resume --trust-unverified: $(tail -3 "$T/trusted.log")"
fi

CK="$T/run/checkpoints/step-00000004"
cp -a "$CK" "$T/ck_nosums"; rm "$T/ck_nosums/checksums.json"
refused "checksums.json: missing" "$JWM" eval --checkpoint "$T/ck_nosums" "${EVAL[@]}" --out "$T/e1"
refused "checksums.json: missing" "$JWM" sweep --checkpoints "$T/ck_nosums" --set episodes=1 --set env=wall --out "$T/s1"
refused "checksums.json: missing" "$JWM" rollout --checkpoint "$T/ck_nosums" --inputs "$T/cache.h5" --out "$T/r1.h5"
if "$JWM" eval --checkpoint "$T/ck_nosums" "${EVAL[@]}" --out "$T/e2" --trust-unverified > /dev/null 2> "$T/e2.err"; then
  ok "eval --trust-unverified"
else
  fail "eval --trust-unverified: $(cat "$T/e2.err")"
fi

# ---- class 9: outputs never land inside a checkpoint (resolved, compared by identity)
before=$(tree_sum "$T/run/checkpoints")
refused "is the same directory as --checkpoint" "$JWM" eval --checkpoint "$CK" "${EVAL[@]}" --out "$CK/sub/.."
refused "lies inside --checkpoint" "$JWM" eval --checkpoint "$T/run/checkpoints/latest" "${EVAL[@]}" --out "$CK/results"
refused "contains --checkpoints" "$JWM" sweep --checkpoints "$T/run/checkpoints/step-*" --set episodes=1 --set env=wall \
  --out "$T/run/checkpoints"
refused "lies inside --checkpoint" "$JWM" rollout --checkpoint "$CK" --inputs "$T/cache.h5" --out "$T/run/checkpoints/latest/p.h5"
[ "$(tree_sum "$T/run/checkpoints")" = "$before" ] || fail "a refused command wrote into the checkpoints"
[ -e "$CK/sub" ] || [ -e "$CK/results" ] && fail "a refused command created a directory inside the checkpoint"

if [ $fails -ne 0 ]; then echo "$fails failure(s)"; exit 1; fi
echo "all passed"
