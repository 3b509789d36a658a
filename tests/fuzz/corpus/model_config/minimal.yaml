predictor:
  variant: adaln_zero
  depth: 1
  frames: 2
