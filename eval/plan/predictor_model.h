// predictor_model.h — the trained predictor as a WorldModel: EncPredWM.unroll on CPU (sliding window W^p, predicted
// visual tokens and per-token proprio embeddings fed back), every candidate through the inference forward together
// in memory-bounded chunks, and backpropagation through the whole unroll for the gradient planners.
// defines: PredictorModelOptions, predictor_model_make
#pragma once
#include <memory>

#include "data/norm_stats.h"
#include "eval/plan/world_model.h"
#include "model/encoder.h"
#include "model/matmul.h"
#include "model/predictor.h"

namespace jwm {

struct PredictorModelOptions {
  int frameskip = 5;          // env actions per model action (the checkpoint's)
  int64_t window = 2;         // W^p ≤ W = train_frames − 1
  int64_t train_frames = 0;   // W+1 frames per training slice (the checkpoint's); 0: the predictor config's frames
  double memory_mb = 2048;    // inference activations budget → candidate chunk size (Note [One chunk rule])
  int64_t max_candidates = 300;  // planner samples per batch the arenas are sized for at construction (more: chunked)
  int64_t horizon = 6;           // longest unroll L the arenas are sized for
  Precision precision = Precision::fp32;
  bool gradients = false;     // allocate the training activations of the gradient planners
};

// weights: with or without a gradient arena (the unroll's backward forms input gradients only).
std::unique_ptr<WorldModel> predictor_model_make(PredictorWeights<float> weights, std::unique_ptr<FrameEncoder> encoder,
                                                 const NormStats& stats, const PredictorModelOptions& o);

}  // namespace jwm
