// run_config_memory.cpp — run_config_memory_check: every allocation a run config implies, against the budget
// (base/size_check.h). Apart from run_config.cpp so that the config's parser (fuzzed alone, tests/fuzz) does not
// link the predictor's arenas.
#include <fmt/format.h>

#include <algorithm>

#include "base/size_check.h"
#include "model/params.h"
#include "model/predictor.h"
#include "trainer/run_config.h"

namespace jwm {

void run_config_memory_check(const RunConfig& c, int ranks) {
  const PredictorConfig& p = c.predictor;
  const int64_t B = c.optim.global_batch / std::max(ranks, 1), T = c.data.train.frames;
  // parameters, gradients, the two AdamW moments and the initialization copy: 5 arenas of the parameter count
  const double params = 5.0 * 4.0 * double(predictor_param_table(p).total);
  memory_check(params, "predictor (" + predictor_config_describe(p) + "): parameters, gradients and AdamW moments");
  // a floating-point estimate first: predictor_acts_make refuses sizes beyond 2^62 naming no key
  const double per_sample = double(T) * double(p.S) * double(std::max(p.D, p.F)) * double(p.depth + 8);
  memory_check(4.0 * per_sample * double(B),
               fmt::format("optimization.global_batch = {} ({} per rank): training activations", c.optim.global_batch, B));
  const double train = 4.0 * double(predictor_acts_make<float>(p, B, T, true, false).floats);
  memory_check(train, fmt::format("optimization.global_batch = {} ({} per rank): training activations",
                                  c.optim.global_batch, B));
  const double batch = 4.0 * double(B) * double(T) * double(p.N * p.encoder_dim + p.action_dim + p.proprio_dim);
  const double loader = batch * double(c.prefetch + 1);
  memory_check(loader, fmt::format("data.prefetch = {} batches of optimization.global_batch = {} ({} per rank)",
                                   c.prefetch, c.optim.global_batch, B));
  const int64_t Vb = c.training.val_batch, Wt = c.training.rollout_window;
  memory_check(4.0 * double(Wt) * double(p.S) * double(std::max(p.D, p.F)) * double(p.depth + 8) * double(Vb),
               fmt::format("training.val_batch = {}: validation activations", Vb));
  const double val = c.training.val_every > 0
                         ? 4.0 * double(predictor_acts_make<float>(p, Vb, Wt, false, false).floats) +
                               4.0 * double(Vb) * double(c.data.val_frames) * double(p.N * p.encoder_dim)
                         : 0.0;
  memory_check(val, fmt::format("training.val_batch = {}: validation activations", Vb));
  memory_check(params + train + loader + val,
               fmt::format("the training run (parameters {:.3g} GB, activations {:.3g} GB, loader {:.3g} GB, "
                           "validation {:.3g} GB)", params / 1e9, train / 1e9, loader / 1e9, val / 1e9));
}

}  // namespace jwm
