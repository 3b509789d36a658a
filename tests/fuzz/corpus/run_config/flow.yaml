predictor: {variant: adaln, encoder_dim: 12, embed_dim: 16, depth: 1, heads: 2, frames: 3, grid_h: 2, grid_w: 2}
data: {cache: c.h5, encoder: pyramid, frames: 3}
optimization: {lr: 1.0e-3, epochs: 1, global_batch: 2}
training: {rollout_steps: 1, seed: 7}
