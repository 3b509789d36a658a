// dims.h — the dimension letters used in every shape comment of jwm, defined once.
//
//   B  batch (trajectory slices per rank, or CEM candidates K at planning time)
//   T  frames in the predictor window (model time steps, after frameskip). In code templated on the scalar
//      type (template <class T>: layers, block, predictor, vit) the letter is taken, so the frame count is
//      spelled T_ there (PredictorActs::Tf is the frame capacity of an activation arena).
//   N  visual tokens per frame = GH * GW (token grid height x width)
//   C  conditioning tokens per frame (sequence conditioning: action/proprio tokens; else 0)
//   L  tokens per sample = T * (C + N)
//   E  encoder width (frozen feature width, e.g. 384 for DINOv2-S)
//   P  predictor embed width (predictor_embed output), D = P + extra feature channels
//   D  predictor residual width (D_tot in the reference)
//   H  attention heads, Dh = D / H head width
//   F  MLP hidden width
//   A  model action dim (frameskip-concatenated env actions)
//   Q  model proprio dim, Qe proprio embedding width
//   K  CEM candidates
#pragma once
