#!/usr/bin/env bash
# test_output_identity.sh — the commands that came with the trainer and the planners compare what they write
# with what they read by file identity (device + inode after links), never by path string: `rollout --out`
# vs --inputs, `eval`/`sweep`/`action-score --out` vs the checkpoint directory (also through
# checkpoints/latest-style symlinks), `train --run-dir` whose config.json is the --config. Each is refused with
# one line before any work and the input is left byte-identical.
# Usage: bash test_output_identity.sh <path-to-jwm> <source-dir>
set -u
JWM=$1
SRC=$(cd "$2" && pwd)
export OMP_NUM_THREADS=1
T=$(mktemp -d /tmp/jwm_test_output_identity.XXXXXX)
trap 'rm -rf "$T"' EXIT
fails=0
fail() { echo "FAIL: $*"; fails=$((fails + 1)); }
# refused <what-must-appear> <command...>: exit non-zero (not a signal), one line, naming the clash.
refused() {
  local want=$1; shift
  timeout 120 "$@" > /dev/null 2> "$T/err"
  local rc=$?
  if [ $rc = 0 ]; then fail "$*: exited 0"; return; fi
  [ $rc -ge 124 ] && fail "$*: exit $rc (crash or hang)"
  [ "$(wc -l < "$T/err")" = 1 ] || fail "$*: expected one error line, got: $(cat "$T/err")"
  grep -q -- "$want" "$T/err" || fail "$*: error lacks '$want': $(cat "$T/err")"
}
mkdir -p "$T/ck" "$T/sub"
printf 'x' > "$T/ck/model.safetensors"
"$JWM" gen-data --env wall --episodes 1 --steps 4 --out "$T/in.h5" --no-progress 2> /dev/null || fail "gen-data"
sum0=$(sha256sum < "$T/in.h5")
ln -s "$T/in.h5" "$T/link.h5"
ln -s "$T/ck" "$T/latest"
cd "$T/sub"

# rollout: --out is --inputs through ./, .. and a symlink
for out in ../in.h5 "$T/./in.h5" ../link.h5; do
  refused "is the same file as --inputs" "$JWM" rollout --checkpoint "$T/ck" --inputs "$T/in.h5" --out "$out"
done
[ "$(sha256sum < "$T/in.h5")" = "$sum0" ] || fail "rollout changed its --inputs"

# eval / sweep / action-score: --out is the checkpoint directory (directly or through a symlink)
refused "is the same directory as --checkpoint" "$JWM" eval --checkpoint "$T/latest" --env wall --out ../ck
refused "is the same directory as --checkpoint" "$JWM" eval --checkpoint "$T/ck" --env wall --out "$T/latest/."
refused "is the same directory as --checkpoints" "$JWM" sweep --checkpoints "$T/c[k]" --out ../latest
refused "is the same directory as --checkpoint" "$JWM" action-score --checkpoint ../ck --data "$T/in.h5" --out "$T/latest"
ls "$T/ck" | grep -qv model.safetensors && fail "a refused command wrote into the checkpoint: $(ls "$T/ck")"

# train: the --config is the run directory's config.json (fresh run, which writes it)
mkdir -p "$T/run"
cp "$SRC/configs/train/wall_cpu.yaml" "$T/run/config.json"
cfg0=$(sha256sum < "$T/run/config.json")
refused "which is the same file as --config" "$JWM" train --config ../run/config.json --run-dir "$T/run" --quiet
[ "$(sha256sum < "$T/run/config.json")" = "$cfg0" ] || fail "train overwrote its --config"

if [ $fails -ne 0 ]; then echo "$fails failure(s)"; exit 1; fi
echo "all passed"
