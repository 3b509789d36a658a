# Finding 7 — data: 1/4, 1/2, 1 and 2x the training episodes (48, 96, 192, 384), at a fixed number of optimizer
# steps (the paper's data-scaling runs fix the iterations across dataset sizes): 20 epochs x 333 iterations, what
# the 192-episode cache gives at global batch 16.
# Base: configs/train/wall_cpu.yaml. The four caches (in the working directory), from one generator seed, so each is
# a prefix of the next (episode i is generated from (seed, i) only, eval/datagen/datagen.h):
#   for n in 48 96 192 384; do
#     mpirun -np 2 jwm gen-data --env wall --episodes $n --seed 1 --out wall_e$n.h5
#     mpirun -np 2 jwm cache --data wall_e$n.h5 --out wall_pyramid_e$n.h5 --encoder pyramid --grid 2
#   done
# Run: jwm study --spec configs/studies/data.yaml --out studies/data   (or slurm/study.sbatch; docs/studies.md)
# Epochs: 20 x 333 steps here, a reduced budget for the lead to tune (docs/results.md: 54 % at 20 epochs, 62 % at 40
# on 48 episodes; the demo, 192 episodes x 40 epochs, 67.7 %).
# Measured for these estimates (2026-12-21, mpirun -np 2, the 2 cores at load 15): one debug-sized epoch of 20
# and of 220 iterations took 6.1 and 26.7 s, i.e. 0.10 s per step; jwm eval at the paper budget 13 s per episode.
# Quiet (docs/results.md, README): 0.022 s per step (7.3 s per 333-step epoch), ~4.5 s per episode. The figures
# below are quiet-machine ones; under load like that multiply by 3-5.
# Compute per cell: 6660 steps ~2.5 min on 2 ranks (docs/results.md: 7.3 s per 333-step epoch), evaluation 32
# episodes ~2.4 min. 4 sizes x 3 seeds = 12 cells: ~60 min.
name: data
base: configs/train/wall_cpu.yaml
set:
  optimization.epochs: 20
  optimization.iterations_per_epoch: 333
axes:
  - key: data.cache
    values: [wall_pyramid_e48.h5, wall_pyramid_e96.h5, wall_pyramid_e192.h5, wall_pyramid_e384.h5]
    baseline: wall_pyramid_e192.h5
    paper_best: wall_pyramid_e384.h5
    paper: "for all datasets and methods, performance clearly increases when scaling data; on Wall the data scaling seems less saturated"
seeds: [1, 2, 3]
train:
  ranks: 2
evaluation:
  episodes: 32
  seeds: [1]
metrics: [success, end_dist]
