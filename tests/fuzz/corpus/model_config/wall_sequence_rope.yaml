# Wall JEPA-WM predictor shapes (jepa-wms-code.md §6.1), conditioning variant 'sequence_rope' (docs/predictor.md).
predictor:
  variant: sequence_rope
  encoder_dim: 384          # DINOv2 ViT-S/14 features
  depth: 6
  heads: 16
  frames: 4                 # W + 1 = 4 frames per training window
  grid_h: 16
  grid_w: 16
  action_dim: 10            # 2-d actions x frameskip 5
  proprio_dim: 2
  proprio: token
  proprio_embed_dim: 384
  embed_dim: 384
