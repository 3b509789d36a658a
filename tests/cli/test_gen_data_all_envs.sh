#!/usr/bin/env bash
# jwm gen-data produces a trajectory dataset for every environment, and jwm cache encodes it.
set -u
JWM="$1"; SRC="$2"; T="$(mktemp -d)"; trap 'rm -rf "$T"' EXIT
fail() { echo "FAIL: $*"; exit 1; }
for env in wall pointmaze pusht tabletop; do
  "$JWM" gen-data --env "$env" --out "$T/$env.h5" --episodes 2 --steps 5 --seed 1 --render-size 32 --no-progress \
    || fail "gen-data $env exited $?"
  [ -f "$T/$env.h5" ] && [ ! -e "$T/$env.h5.partial" ] || fail "$env: no finished file"
  shape="$(h5ls "$T/$env.h5/episodes/000001/frames" 2>&1)" || fail "$env: no episode 1 frames: $shape"
  echo "$shape" | grep -q "{5, 32, 32, 3}" || fail "$env: frames shape: $shape"
  "$JWM" cache --data "$T/$env.h5" --out "$T/${env}_cache.h5" --quiet || fail "cache $env exited $?"
done
echo "1 passed, 0 failed"
