# study_tiny.sh — sourced by the study tests: the tiny study of tests/cli/test_study.sh and test_slurm_study.sh.
# defines: study_tiny_spec DIR — writes DIR/wall.h5, DIR/cache.h5 (wall_cache.sh) and DIR/tiny.yaml, a study of
#          2 axes x 2 values x 2 training seeds (predictor.depth 1/2, a training axis: 4 cells; eval.objective L2/L1,
#          an evaluation axis: the cells are shared) with debug-sized training (2 epochs x 2 iterations of batch 2,
#          no validation) and 2 episodes of a tiny CEM per evaluation; prints the spec's path. Needs $JWM and $SRC.
. "$SRC/tests/cli/wall_cache.sh"
study_tiny_spec() {
  local dir=$1
  wall_cache_make "$dir" 16 30 1
  cat > "$dir/tiny.yaml" <<YAML
name: tiny
base: $SRC/configs/train/wall_cpu.yaml
set:
  data.cache: $dir/cache.h5
  predictor.grid_h: 8           # the caches of wall_cache.sh have the pyramid's default 8x8 tokens
  predictor.grid_w: 8
  optimization.epochs: 2
  optimization.iterations_per_epoch: 2
  optimization.global_batch: 2
  training.val_every: 0
axes:
  - key: predictor.depth
    values: [1, 2]
    baseline: 1
    paper_best: 2
    paper: "deeper predictors plan better"
  - key: eval.objective
    values: [L2, L1]
    paper_best: L2
seeds: [1, 2]
train:
  ranks: 1
evaluation:
  episodes: 2
  seeds: [1]
  set: {samples: 24, elites: 4, iterations: 3, max_steps: 60}
YAML
  echo "$dir/tiny.yaml"
}
