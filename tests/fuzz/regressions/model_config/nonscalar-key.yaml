predictor:
  [depth]: 6
