// datagen.h — `jwm gen-data`: random-policy / scripted-expert trajectory datasets for every environment.
// defines: DatagenOptions, DataPolicy, datagen_run, datagen_droid_run, datagen_policy_<env>
//
// Deterministic given the seed; MPI-parallel over episodes with the same output for any rank count
// (episode i is generated from seed_for(seed, i) only, never from rank-local RNG state).
#pragma once
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "comm/comm.h"
#include "eval/envs/env.h"

namespace jwm {

struct DatagenOptions {
  std::string env;             // env_names()
  std::string out;             // output path (.h5 file, or a directory for format "droid")
  std::string format = "h5";   // "h5" (data/trajectory.h) or "droid" (DROID raw layout, tabletop only)
  int64_t episodes = -1;       // -1: the environment's reference size
  int64_t steps = -1;          // -1: the environment's reference episode length
  uint64_t seed = 0;
  int render_size = -1;        // -1: the environment's native render size
  double noise = -1;           // action-noise level of scripted experts; -1: the env's default schedule
  bool progress = true;        // progress bar on stderr (rank 0)
};

// Chooses the env action to take; one instance per episode, seeded per episode.
class DataPolicy {
 public:
  virtual ~DataPolicy() = default;
  virtual void begin_episode(Env& env, uint64_t episode_seed) = 0;
  virtual std::vector<double> act(Env& env) = 0;
  // Episode length this policy wants (may vary per episode, e.g. Push-T 100–300).
  virtual int64_t episode_steps() const = 0;
};

// Per-environment data policies and default sizes, defined in each eval/envs/<env>.cpp.
std::unique_ptr<DataPolicy> datagen_policy_wall(const DatagenOptions& o);
std::unique_ptr<DataPolicy> datagen_policy_pointmaze(const DatagenOptions& o);
std::unique_ptr<DataPolicy> datagen_policy_pusht(const DatagenOptions& o);
std::unique_ptr<DataPolicy> datagen_policy_tabletop(const DatagenOptions& o);
int64_t datagen_default_episodes(const std::string& env);

void datagen_run(Comm& comm, const DatagenOptions& o);        // eval/datagen.cpp
void datagen_droid_run(Comm& comm, const DatagenOptions& o);  // eval/datagen_droid.cpp (tabletop → DROID layout)

}  // namespace jwm
