# DROID-style robot data at paper scale: DINOv3-L features at 256 (16x16 x 1024), depth 12, no proprio, frameskip 1,
# 300 iterations per epoch x 315 epochs, 4 nodes x 8 ranks x 8 = 256, betas (0.9, 0.995) (jepa-wms-code.md §2-§3).
# Cache: jwm gen-data --env droid-import ... then jwm cache --encoder dinov3_vitl16 --weights ... --resolution 256.
predictor:                  # the DROID JEPA-WM (jepa-wms-code.md §1): 228,835,328 parameters
  variant: adaln
  encoder_dim: 1024           # DINOv3 ViT-L/16 patch tokens
  embed_dim: 1024
  depth: 12
  heads: 16                   # Dh = 64
  frames: 4
  grid_h: 16                  # 256 / 16
  grid_w: 16
  action_dim: 7               # frameskip 1: one 7-d action (dxyz, drot, gripper) per frame
  proprio: none
data:
  cache: droid_dinov3.h5
  encoder: dinov3_vitl16
  standardize_features: false # normalize_reps false: the DINO features as they come
  frameskip: 1
  val_frames: 8               # num_frames_val
  split_ratio: 0.9
  seed: 234
  shuffle: true
optimization:               # jepa-wms-code.md §3: AdamW, constant lr, cosine weight decay, clip after the reduction
  lr: 5.0e-4
  weight_decay: 1.0e-7
  final_weight_decay: 1.0e-6
  beta1: 0.9
  beta2: 0.995
  eps: 1.0e-8
  clip_grad: 1.0
  epochs: 315
  iterations_per_epoch: 300        # fixed, as the reference
  global_batch: 256            # 4 nodes x 8 ranks x batch 8
training:
  rollout_steps: 2            # 2-step rollout, last-gradient only, on a random ground-truth prefix
  rollout_window: 3           # ctxt_window_train_rollout
  precision: bf16             # the reference trains in bf16 autocast (fp32 master weights)
  val_every: 200              # light_eval_freq
  val_batch: 4
  val_steps: 6                # data_traj_rollout_eval: 6 unroll steps
