// params.h — the parameter table and the flat arenas it carves.
// defines: ParamEntry, ParamTable, BlockParams, PredictorParams, predictor_param_table, predictor_point_params,
//          predictor_init_params
//
// Note [Flat arenas]: parameters, gradients and AdamW moments are each ONE contiguous fp32 buffer with the
// same layout, described by one table {name, shape, offset, decay}. Zero-grad is one memset, the gradient
// all-reduce one MPI call, AdamW one loop per table entry, and a checkpoint the table plus the buffer.
// The layout is block-major (each predictor block's tensors are contiguous) so a block's gradient can later
// be reduced as soon as its backward finishes.
#pragma once
#include <cstdint>
#include <string>
#include <vector>

#include "model/config.h"

namespace jwm {

struct ParamEntry {
  std::string name;            // official state-dict key
  std::vector<int64_t> shape;  // torch shape
  int64_t offset = 0;          // floats from the arena start
  int64_t numel = 0;
  bool decay = false;          // AdamW weight decay applies (rank ≥ 2 and not a bias)
};

struct ParamTable {
  std::vector<ParamEntry> entries;
  int64_t total = 0;                     // floats
  std::vector<int64_t> block_begin;      // arena offset of predictor_blocks.{i}, one per block, plus end
  const ParamEntry* find(const std::string& name) const;
  const ParamEntry& at(const std::string& name) const;  // throws naming the key
};

ParamTable predictor_param_table(const PredictorConfig& c);

template <class T>
struct BlockParams {
  T *norm1_w, *norm1_b;  // (D)
  T *qkv_w, *qkv_b;      // (3D, D), (3D)
  T *proj_w, *proj_b;    // (D, D), (D)
  T *norm2_w, *norm2_b;  // (D)
  T *fc1_w, *fc1_b;      // (F, D), (F)
  T *fc2_w, *fc2_b;      // (D, F), (D)
  T *mod_w, *mod_b;      // (6D, D), (6D); null unless cond = adaln
};

template <class T>
struct PredictorParams {
  T *prop_w, *prop_b;    // (Qe, Q, 1), (Qe); null when proprio = none
  T *embed_w, *embed_b;  // (P, E), (P)
  T *act_w, *act_b;      // (Aout, A), (Aout)
  std::vector<BlockParams<T>> blocks;
  T *norm_w, *norm_b;    // (D)
  T *proj_w, *proj_b;    // (E, P), (E)
};

// Points every tensor into `arena` (params, grads or moments alike).
template <class T>
PredictorParams<T> predictor_point_params(const PredictorConfig& c, const ParamTable& t, T* arena);

// The reference init (docs/predictor.md "Init"), deterministic in seed.
void predictor_init_params(const PredictorConfig& c, const ParamTable& t, float* arena, uint64_t seed);

}  // namespace jwm
