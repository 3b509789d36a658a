// sampler.cpp — per-epoch permutation and the (step, rank) → items map of sampler.h.
#include "data/sampler.h"

#include "base/check.h"
#include "data/slices.h"

namespace jwm {

namespace {
constexpr uint64_t kEpochTag = 0x45504f4348ull;  // "EPOCH"
}  // namespace

DistributedSampler::DistributedSampler(int64_t n_items, const SamplerConfig& cfg) : n_(n_items), cfg_(cfg) {
  JWM_CHECK(n_ >= 0, "sampler: negative item count {}", n_);
  JWM_CHECK(cfg_.world >= 1 && cfg_.rank >= 0 && cfg_.rank < cfg_.world, "sampler: rank {} not in [0, world={})",
            cfg_.rank, cfg_.world);
  JWM_CHECK(cfg_.global_batch >= 1, "sampler: global batch must be >= 1, got {}", cfg_.global_batch);
  JWM_CHECK(cfg_.global_batch % cfg_.world == 0,
            "sampler: global batch {} is not divisible by the rank count {} (expected a multiple)", cfg_.global_batch,
            cfg_.world);
  local_ = cfg_.global_batch / cfg_.world;
  JWM_CHECK(cfg_.steps_per_epoch >= 0, "sampler: steps_per_epoch must be >= 0, got {}", cfg_.steps_per_epoch);
  steps_ = cfg_.drop_last ? n_ / cfg_.global_batch : (n_ + cfg_.global_batch - 1) / cfg_.global_batch;
  if (cfg_.steps_per_epoch > 0 && n_ > 0) steps_ = cfg_.steps_per_epoch;
}

void DistributedSampler::epoch_order(std::vector<int64_t>& out, int64_t epoch) const {
  const int64_t e = cfg_.shuffle ? epoch : 0;
  rng_permutation(out, n_, rng_key(cfg_.seed, kEpochTag, static_cast<uint64_t>(e)));
}

void DistributedSampler::local_draws(std::vector<Draw>& out, const std::vector<int64_t>& order, int64_t step) const {
  JWM_CHECK(static_cast<int64_t>(order.size()) == n_, "sampler: epoch order has {} items, expected {}", order.size(),
            n_);
  JWM_CHECK(step >= 0 && step < steps_, "sampler: step {} out of range [0, {}) for this epoch", step, steps_);
  out.resize(static_cast<size_t>(local_));
  const int64_t base = step * cfg_.global_batch + cfg_.rank * local_;
  for (int64_t j = 0; j < local_; ++j) {
    const int64_t pos = base + j;
    out[j] = {order[static_cast<size_t>(pos % n_)], pos};  // pos ≥ n: drop_last = false or steps_per_epoch (wrap)
  }
}

void DistributedSampler::global_draws(std::vector<Draw>& out, const std::vector<int64_t>& order, int64_t step) const {
  JWM_CHECK(step >= 0 && step < steps_, "sampler: step {} out of range [0, {}) for this epoch", step, steps_);
  out.resize(static_cast<size_t>(cfg_.global_batch));
  for (int64_t j = 0; j < cfg_.global_batch; ++j) {
    const int64_t pos = step * cfg_.global_batch + j;
    out[j] = {order[static_cast<size_t>(pos % n_)], pos};
  }
}

}  // namespace jwm
