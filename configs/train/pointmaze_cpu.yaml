# PointMaze (U-maze, MuJoCo) at CPU scale: the model of configs/train/wall_cpu.yaml with this task's action and proprio
# dims — the paper's JEPA-WM objective and optimizer (jepa-wms-code.md §6.1) on features of the
# built-in `pyramid` encoder pooled to 2x2 tokens of width 12. Make the cache with:
#   jwm gen-data --env pointmaze --episodes 768 --steps 50 --seed 1 --out pointmaze.h5 && jwm cache --data pointmaze.h5 --out pointmaze_pyramid.h5 --encoder pyramid --grid 2
# then: mpirun -n 2 jwm train --config configs/train/pointmaze_cpu.yaml --run-dir runs/pointmaze_cpu
# On that data (53 520 steps, ~4 min at 224 it/s on 2 quiet cores): CEM L2 56.9 % mean of 3 training seeds, 48
# episodes each (docs/results.md "What limits each task"; the paper's JEPA-WM: 83.9).
predictor:
  variant: adaln
  encoder_dim: 12           # pyramid features
  embed_dim: 48
  depth: 3
  heads: 4                  # D = 48 + 16 = 64, Dh = 16
  frames: 4                 # W + 1
  grid_h: 2                 # the 2x2 planning scale (docs/results.md: 16x cheaper to plan than 8x8)
  grid_w: 2
  action_dim: 10            # 2-d actions x frameskip 5
  proprio: feature
  proprio_dim: 4
  proprio_embed_dim: 16
data:
  cache: pointmaze_pyramid.h5
  encoder: pyramid
  standardize_features: true   # pyramid features are dominated by the static scene (data/norm_stats.h)
  frameskip: 5
  val_frames: 8
  split_ratio: 0.9
  seed: 234
optimization:
  lr: 5.0e-4
  final_lr: 1.0e-6          # [ours] cosine decay over the run (the paper: constant); 41.7 -> 56.9 % with 2x data (docs/results.md)
  weight_decay: 1.0e-7
  final_weight_decay: 1.0e-6
  clip_grad: 1.0
  epochs: 40
  global_batch: 16
training:
  rollout_steps: 2
  rollout_window: 3
  val_every: 100
  val_batch: 4
  val_steps: 6
