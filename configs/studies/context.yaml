# Finding 5 — planning context W^p (eval.window: the predictor's sliding context while it unrolls a plan) 1, 2, 3,
# for one model trained with W = 3 (W^p <= W). An evaluation axis: each seed trains once.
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
# Compute per cell (one training, three evaluations): training ~2.5 min, evaluations 3 x ~2.4 min. 3 cells: ~30 min.
name: context
base: configs/train/wall_cpu.yaml
set:
  optimization.epochs: 20
axes:
  - key: eval.window
    values: [1, 2, 3]
    baseline: 2
    paper_best: 2
    paper: "W^p = 2 yields the maximal success rate while being more computationally efficient; the predictor needs two frames of context to infer velocity (W = 1 is much worse)"
seeds: [1, 2, 3]
train:
  ranks: 2
evaluation:
  episodes: 32
  seeds: [1]
metrics: [success, end_dist]
