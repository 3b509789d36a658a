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
