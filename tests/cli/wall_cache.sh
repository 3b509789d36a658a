# wall_cache.sh — sourced by the CLI tests that train: a small Wall dataset (gen-data) and its pyramid feature cache.
# defines: wall_cache_make DIR EPISODES STEPS SEED — writes DIR/wall.h5 and DIR/cache.h5, or prints FAIL and exits 1.
# Needs $JWM.
wall_cache_make() {
  local dir=$1 episodes=$2 steps=$3 seed=$4
  "$JWM" gen-data --env wall --out "$dir/wall.h5" --episodes "$episodes" --steps "$steps" --seed "$seed" --quiet \
    > "$dir/gen.log" 2>&1 || { echo "FAIL: gen-data: $(cat "$dir/gen.log")"; exit 1; }
  "$JWM" cache --data "$dir/wall.h5" --out "$dir/cache.h5" --encoder pyramid --quiet > "$dir/cache.log" 2>&1 \
    || { echo "FAIL: cache: $(cat "$dir/cache.log")"; exit 1; }
}

# wall_cpu_config DIR — writes DIR/wall_cpu.yaml: configs/train/wall_cpu.yaml with the token grid of the caches
# above (the pyramid's default 8×8; the config's own default is the 2×2 planning scale, docs/results.md) and
# prints its path. The tests that train on these caches check mechanics, whose timing assumes 8×8 steps.
# Needs $SRC.
wall_cpu_config() {
  local out="$1/wall_cpu.yaml"
  sed -e 's/^\(  grid_[hw]:\) *2\b.*/\1 8/' "$SRC/configs/train/wall_cpu.yaml" > "$out"
  [ "$(grep -cE '^  grid_[hw]: 8$' "$out")" = 2 ] || { echo "FAIL: wall_cpu_config: no 2x2 grid to replace in wall_cpu.yaml" >&2; exit 1; }
  echo "$out"
}
