# Finding 3 — proprioception: the predictor with the proprioceptive encoder (proprio: feature) against visual input
# only (proprio: none).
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
# Compute per cell: training ~2.5 min, evaluation 32 episodes ~2.4 min. 2 values x 3 seeds = 6 cells: ~30 min.
name: proprio
base: configs/train/wall_cpu.yaml
set:
  optimization.epochs: 20
axes:
  - key: predictor.proprio
    values: [feature, none]
    baseline: feature
    paper_best: feature
    paper: "models trained with proprioceptive input are consistently better than without"
seeds: [1, 2, 3]
train:
  ranks: 2
evaluation:
  episodes: 32
  seeds: [1]
metrics: [success, end_dist]
