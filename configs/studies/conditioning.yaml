# Finding 2 — predictor conditioning: AdaLN (+RoPE) against AdaLN-zero, feature conditioning (sincos, RoPE) and
# sequence conditioning (RoPE), the five variants of model/predictor.h (docs/predictor.md; configs/predictor/ has
# them at the paper's shapes).
# Base: configs/train/wall_cpu.yaml (the Wall cpu model: 2x2 pyramid tokens, D = 64, depth 3) on the demo's cache
# wall_pyramid.h5 (192 episodes x 50 steps, grid 2; in the working directory):
#   mpirun -np 2 jwm gen-data --env wall --episodes 192 --seed 1 --out wall.h5
#   mpirun -np 2 jwm cache --data wall.h5 --out wall_pyramid.h5 --encoder pyramid --grid 2
# Run: jwm study --spec configs/studies/NAME.yaml --out studies/NAME   (or slurm/study.sbatch; docs/studies.md)
# Epochs: 20 here, a reduced budget for the lead to tune from the success-against-epochs curve (docs/results.md:
# 54 % at 20 epochs, 62 % at 40 on 48 episodes; the demo, 192 episodes x 40 epochs, 67.7 %).
# Measured for these estimates (2026-12-21, mpirun -np 2, the 2 cores at load 15): one debug-sized epoch of 20
# and of 220 iterations took 6.1 and 26.7 s, i.e. 0.10 s per step; jwm eval at the paper budget 13 s per episode.
# Quiet (docs/results.md, README): 0.022 s per step (7.3 s per 333-step epoch), ~4.5 s per episode. The figures
# below are quiet-machine ones; under load like that multiply by 3-5.
# Compute per cell: training ~2.5 min (feature and sequence conditioning differ in width and tokens: within ~1.5x),
# evaluation 32 episodes ~2.4 min. 5 variants x 3 seeds = 15 cells: ~75 min.
name: conditioning
base: configs/train/wall_cpu.yaml
set:
  optimization.epochs: 20
  # feature conditioning concatenates the action embedding to each token: D = 48 + 16 + 8 = 72 (heads 4 must
  # divide it; the paper's feature-conditioned predictors are wider than their AdaLN ones too); the other variants
  # do not read it
  predictor.action_embed_dim: 8
axes:
  - key: predictor.variant
    values: [adaln, adaln_zero, feature_sincos, feature_rope, sequence_rope]
    baseline: adaln
    paper_best: adaln
    paper: "AdaLN with RoPE achieves the best average performance across environments, but the advantage is slight and task-dependent"
seeds: [1, 2, 3]
train:
  ranks: 2
evaluation:
  episodes: 32
  seeds: [1]
metrics: [success, end_dist]
