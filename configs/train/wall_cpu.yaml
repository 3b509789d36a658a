# Wall at CPU scale: the paper's JEPA-WM objective and optimizer (jepa-wms-code.md §6.1) on features of the
# built-in `pyramid` encoder pooled to 2x2 tokens of width 12, with a narrow predictor so an epoch takes minutes on a
# laptop. Make the cache with:
#   jwm gen-data --env wall --out wall.h5 && jwm cache --data wall.h5 --out wall_pyramid.h5 --encoder pyramid --grid 2
# then: mpirun -n 2 jwm train --config configs/train/wall_cpu.yaml --run-dir runs/wall_cpu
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
  proprio_dim: 2
  proprio_embed_dim: 16
data:
  cache: wall_pyramid.h5
  encoder: pyramid
  standardize_features: true   # pyramid features are dominated by the static scene (data/norm_stats.h)
  frameskip: 5
  val_frames: 8
  split_ratio: 0.9
  seed: 234
optimization:
  lr: 5.0e-4
  final_lr: 1.0e-6          # [ours] cosine decay over the run (the paper: constant); Wall 768 x 60, 3 seeds: 78.1 -> 85.4 % (docs/results.md)
  weight_decay: 1.0e-7
  final_weight_decay: 1.0e-6
  clip_grad: 1.0
  epochs: 10
  global_batch: 16
training:
  rollout_steps: 2
  rollout_window: 3
  val_every: 100
  val_batch: 4
  val_steps: 6
