# wall_cache.sh — sourced by the CLI tests that train: a small Wall dataset (gen-data) and its pyramid feature cache.
# defines: wall_cache_make DIR EPISODES STEPS SEED — writes DIR/wall.h5 and DIR/cache.h5, or prints FAIL and exits 1;
#          wall_cpu_config DIR; wall_stopped_run DIR (below).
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

# wall_stopped_run DIR — a small Wall cache (8 episodes of 30 steps) and DIR/run trained on it (depth 1, 2 epochs x 3
# iterations, global batch 4, no validation), stopped as if preempted after 4 steps: latest -> step-00000004, the
# middle of epoch 2. Sets CFG and SMALL (the config and --set list it trained with). Needs $JWM and $SRC.
wall_stopped_run() {
  local dir=$1
  wall_cache_make "$dir" 8 30 1
  CFG=$(wall_cpu_config "$dir") || exit 1
  SMALL=(--set data.cache="$dir/cache.h5" --set predictor.depth=1 --set optimization.epochs=2
         --set optimization.iterations_per_epoch=3 --set optimization.global_batch=4 --set training.val_every=0)
  "$JWM" train --config "$CFG" "${SMALL[@]}" --run-dir "$dir/run" --stop-after-steps 4 --quiet > "$dir/train.log" 2>&1 \
    || { echo "FAIL: train: $(tail -3 "$dir/train.log")"; exit 1; }
  [ "$(readlink "$dir/run/checkpoints/latest")" = step-00000004 ] \
    || { echo "FAIL: latest -> $(readlink "$dir/run/checkpoints/latest")"; exit 1; }
}
