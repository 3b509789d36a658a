# Finding 1 — the planner: CEM L2 against CEM L1, NG (our diagonal CMA-ES), GD and Adam (L2) on Wall.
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
# Compute per cell (one training, eight evaluations): training 20 epochs x 333 steps at 7.3 s per epoch on 2 ranks
# (docs/results.md) = 2.5 min; an evaluation of 32 episodes at ~4.5 s per episode on 2 ranks (README: the demo's
# CEM at the paper's budget) = 2.4 min, x 8 (4 planners x 2 objectives) = 19 min. 3 cells (seeds): ~65 min.
# The training axes are none: every grid point shares the seed's cell (an eval.* axis trains nothing new).
name: planner
base: configs/train/wall_cpu.yaml
set:
  optimization.epochs: 20
axes:
  - key: eval.planner
    values: [cem, cmaes, gd, adam]
    baseline: cem
    paper_best: cem
    paper: "CEM L2 performs best overall; on 2D navigation (Wall, Push-T, Maze) gradient-based methods perform very poorly (GD: zero success on Wall)"
  - key: eval.objective
    values: [L2, L1]
    baseline: L2
    paper_best: L2
    paper: "CEM L2 performs best overall (against CEM L1)"
seeds: [1, 2, 3]
train:
  ranks: 2
evaluation:
  episodes: 32
  seeds: [1]
metrics: [success, end_dist]
