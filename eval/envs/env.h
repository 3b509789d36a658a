// env.h — the one interface every simulated environment implements (Wall, PointMaze, Push-T, tabletop arm).
// defines: EnvSpec, EpisodeInit, Env, env_make, env_names
//
// State, proprio and actions are doubles in the environment's own (unnormalized) units. Actions are ONE
// environment action (not frameskip-concatenated); planners undo the model-action layout before stepping.
// Rendering writes uint8 RGB (h, w, 3) row-major at any requested size.
#pragma once
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

namespace jwm {

struct EnvSpec {
  std::string name;        // "wall", "pointmaze", "pusht", "tabletop"
  int action_dim = 0;      // env action dim
  int proprio_dim = 0;
  int state_dim = 0;       // full simulator state (set_state round-trips it exactly)
  double control_hz = 0;   // environment steps per second
  int render_size = 0;     // native render resolution (square)
  int max_episode_steps = 0;
};

struct EpisodeInit {
  std::vector<double> init_state;  // (S)
  std::vector<double> goal_state;  // (S)
};

class Env {
 public:
  virtual ~Env() = default;
  virtual const EnvSpec& spec() const = 0;
  // Seeds the environment RNG and puts the env in a sampled initial state.
  virtual void reset(uint64_t seed) = 0;
  virtual void set_state(std::span<const double> s) = 0;   // (S)
  virtual std::vector<double> state() const = 0;           // (S)
  virtual std::vector<double> proprio() const = 0;         // (Q)
  virtual void step(std::span<const double> a) = 0;        // one env action (A)
  virtual void render(uint8_t* rgb, int h, int w) = 0;     // (h, w, 3)
  // Success of the current state against a goal state, by the environment's rule.
  virtual bool success(std::span<const double> goal_state) const = 0;
  // Seeded start/goal sampler of the evaluation protocol (reproduces the reference's draws where stated).
  virtual EpisodeInit sample_init_goal(uint64_t seed) = 0;
  // The scripted expert's next action toward goal_state (S) from the current state: the goal source `expert`
  // runs it from the initial state. Environments without one throw jwm::Error naming the environment.
  virtual std::vector<double> expert_act(std::span<const double> goal_state) const;
};

// Throws jwm::Error naming the value and listing env_names() for an unknown name. The rows behind both:
// eval/envs/registry.h.
std::unique_ptr<Env> env_make(const std::string& name);
std::vector<std::string> env_names();

}  // namespace jwm
