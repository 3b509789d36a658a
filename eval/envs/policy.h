// policy.h — DataPolicy: what acts in an environment while its training data is recorded (random walks,
// scripted experts), one per environment, beside the Env it drives.
// defines: DataPolicyOptions, DataPolicy, data_policy_make, data_policy_reference_episodes, data_policy_<env>
//
// A policy is seeded per episode, so an episode depends on its seed alone (dataset generation relies on
// this to give the same dataset for any rank count; eval/datagen/).
#pragma once
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "eval/envs/env.h"

namespace jwm {

struct DataPolicyOptions {
  int64_t steps = -1;  // episode length in frames; -1: the environment's reference length
  double noise = -1;   // action-noise level of scripted experts; -1: the environment's default schedule
};

// Chooses the env action to take; one instance serves many episodes, each begun with its own seed.
class DataPolicy {
 public:
  virtual ~DataPolicy() = default;
  virtual void begin_episode(Env& env, uint64_t episode_seed) = 0;
  virtual std::vector<double> act(Env& env) = 0;
  // Episode length this policy wants (may vary per episode, e.g. Push-T 100–300).
  virtual int64_t episode_steps() const = 0;
};

// Throws jwm::Error naming the value and listing env_names() for an unknown name (registry.cpp).
std::unique_ptr<DataPolicy> data_policy_make(const std::string& env, const DataPolicyOptions& o);
// Episodes in the environment's reference dataset (the size `jwm gen-data` writes by default).
int64_t data_policy_reference_episodes(const std::string& env);

// Defined in each eval/envs/<env>.cpp.
std::unique_ptr<DataPolicy> data_policy_wall(const DataPolicyOptions& o);
std::unique_ptr<DataPolicy> data_policy_pointmaze(const DataPolicyOptions& o);
std::unique_ptr<DataPolicy> data_policy_pusht(const DataPolicyOptions& o);
std::unique_ptr<DataPolicy> data_policy_tabletop(const DataPolicyOptions& o);

}  // namespace jwm
