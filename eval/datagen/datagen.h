// datagen.h — `jwm gen-data`: random-policy / scripted-expert trajectory datasets for every environment.
// defines: DatagenOptions, datagen_run, datagen_droid_run
//
// Deterministic given the seed; MPI-parallel over episodes with the same output for any rank count
// (episode i is generated from its episode seed rng_seed_mix(seed, i) only, never from rank-local RNG state).
// The environments and their data policies live below, in eval/envs/ (env.h, policy.h).
#pragma once
#include <cstdint>
#include <string>

#include "comm/comm.h"

namespace jwm {

struct DatagenOptions {
  std::string env;             // env_names()
  std::string out;             // output path (.h5 file, or a directory for format "droid")
  std::string format = "h5";   // "h5" (data/trajectory.h) or "droid" (DROID raw layout, tabletop only)
  int64_t episodes = -1;       // -1: the environment's reference size (data_policy_reference_episodes)
  int64_t steps = -1;          // -1: the environment's reference episode length
  uint64_t seed = 0;
  int render_size = -1;        // -1: the environment's native render size
  double noise = -1;           // action-noise level of scripted experts; -1: the env's default schedule
  bool progress = true;        // progress bar on stderr (rank 0)
};

// Either format: "h5" here (eval/datagen/datagen.cpp), "droid" handed to datagen_droid_run.
void datagen_run(Comm& comm, const DatagenOptions& o);
// Tabletop → DROID raw layout (eval/datagen/droid.cpp).
void datagen_droid_run(Comm& comm, const DatagenOptions& o);

}  // namespace jwm
