# Push-T at paper scale: Wall's predictor with proprio = agent position + velocity (4), 4 nodes x 8 ranks x 8 = 256
# per step, fixed slice order (jepa-wms-code.md §2, §6.1).
predictor:                  # the Wall JEPA-WM (jepa-wms-code.md §6.1): ViT-S predictor, D = 384 + 16 = 400
  variant: adaln
  encoder_dim: 384            # DINOv2 ViT-S/14 patch tokens
  embed_dim: 384
  depth: 6
  heads: 16                   # Dh = 25
  frames: 4                   # num_hist 3 + num_pred 1
  grid_h: 16                  # 224 / 14
  grid_w: 16
  action_dim: 10              # 2-d actions x frameskip 5
  proprio: feature
  proprio_dim: 4
  proprio_embed_dim: 16
data:
  cache: pusht_dinov2.h5
  encoder: dinov2_vits14
  standardize_features: false # normalize_reps false: the DINO features as they come
  frameskip: 5
  val_frames: 8               # num_frames_val
  split_ratio: 0.9
  seed: 234
  shuffle: false
optimization:               # jepa-wms-code.md §3: AdamW, constant lr, cosine weight decay, clip after the reduction
  lr: 5.0e-4
  weight_decay: 1.0e-7
  final_weight_decay: 1.0e-6
  beta1: 0.9
  beta2: 0.999
  eps: 1.0e-8
  clip_grad: 1.0
  epochs: 50
  iterations_per_epoch: 0        # 0: len(loader)
  global_batch: 256            # 4 nodes x 8 ranks x batch 8
training:
  rollout_steps: 2            # 2-step rollout, last-gradient only, on a random ground-truth prefix
  rollout_window: 3           # ctxt_window_train_rollout
  precision: bf16             # the reference trains in bf16 autocast (fp32 master weights)
  val_every: 200              # light_eval_freq
  val_batch: 4
  val_steps: 6                # data_traj_rollout_eval: 6 unroll steps
