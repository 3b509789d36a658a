[predictor]: {}
