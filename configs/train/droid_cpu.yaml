# DROID-style at CPU scale: the model of configs/train/wall_cpu.yaml on a DROID-layout dataset (`jwm import-droid`
# output: 4 fps, 7-d pose-difference actions, never normalized) with the DROID JEPA-WM's conditioning of
# configs/train/droid_paper.yaml (frameskip 1, no proprio) on features of the built-in `pyramid` encoder pooled to
# 2x2 tokens of width 12. Offline, the tabletop arm records in the DROID raw layout:
#   jwm gen-data --env tabletop --format droid --out droid_raw && jwm import-droid --in droid_raw --out droid.h5
#   jwm cache --data droid.h5 --out droid_pyramid.h5 --encoder pyramid --grid 2
# then: mpirun -n 2 jwm train --config configs/train/droid_cpu.yaml --run-dir runs/droid_cpu
# and:  jwm action-score --checkpoint runs/droid_cpu/checkpoints/latest --data droid.h5 --out runs/droid_cpu/as
predictor:
  variant: adaln
  encoder_dim: 12           # pyramid features
  embed_dim: 64
  depth: 3
  heads: 4                  # D = 64 (no proprio), Dh = 16
  frames: 4                 # W + 1
  grid_h: 2                 # the 2x2 planning scale (docs/results.md: 16x cheaper to plan than 8x8)
  grid_w: 2
  action_dim: 7             # frameskip 1: one 7-d action (dxyz, drot, gripper) per frame
  proprio: none
data:
  cache: droid_pyramid.h5
  encoder: pyramid
  standardize_features: true   # pyramid features are dominated by the static scene (data/norm_stats.h)
  frameskip: 1
  val_frames: 8
  split_ratio: 0.9
  seed: 234
optimization:
  lr: 5.0e-4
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
