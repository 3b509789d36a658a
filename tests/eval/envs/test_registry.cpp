// test_registry.cpp — the environment and task table (eval/envs/registry.h) is complete and consistent: every
// name has one row, each row fits the Env it makes (dims of its stats, its success coordinates), its success
// radius is the one its Env's success rule uses, its goal source works on that Env, and an unknown name is a
// one-line error listing the expected names.
#include <gtest/gtest.h>

#include <cmath>
#include <set>
#include <string>
#include <vector>

#include "base/check.h"
#include "eval/envs/registry.h"

namespace jwm {
namespace {

// The message of the jwm::Error fn throws, without JWM_FAIL's "file.cpp:line: " prefix ("" if it throws none).
template <class Fn>
std::string error_of(Fn fn) {
  try {
    fn();
  } catch (const Error& e) {
    const std::string m = e.what();
    EXPECT_EQ(m.find('\n'), std::string::npos) << m;  // one line
    const std::size_t p = m.find(".cpp:");
    return p == std::string::npos ? m : m.substr(m.find(": ", p) + 2);
  }
  return "";
}

TEST(Registry, EveryEnvironmentNameHasOneRow) {
  const std::vector<std::string> names = env_names();
  ASSERT_EQ(names, (std::vector<std::string>{"wall", "pointmaze", "pusht", "tabletop"}));
  ASSERT_EQ(env_registry().size(), names.size());
  for (const std::string& n : names) {
    SCOPED_TRACE(n);
    const EnvInfo& e = env_info(n);
    EXPECT_EQ(e.name, n);
    EXPECT_EQ(env_make(n)->spec().name, n);  // the row makes its own simulator
    EXPECT_EQ(env_make(n)->spec().state_dim, e.state_dim);
    EXPECT_NE(data_policy_make(n, DataPolicyOptions{}), nullptr);
    EXPECT_EQ(data_policy_reference_episodes(n), e.reference_episodes);
    EXPECT_GT(e.reference_episodes, 0);
    EXPECT_FALSE(e.tasks.empty());
    EXPECT_EQ(eval_task_of_env(n), e.tasks.front().name);
  }
  // the sizes environments.md gives; tabletop is ours
  EXPECT_EQ(data_policy_reference_episodes("wall"), 1920);
  EXPECT_EQ(data_policy_reference_episodes("pointmaze"), 2000);
  EXPECT_EQ(data_policy_reference_episodes("pusht"), 18500);
  EXPECT_EQ(data_policy_reference_episodes("tabletop"), 200);
  EXPECT_EQ(eval_task_of_env("tabletop"), "tabletop-reach");
}

TEST(Registry, EveryTaskNameHasOneRowThatFitsItsEnv) {
  const std::vector<std::string> tasks = eval_env_names();
  ASSERT_EQ(tasks, (std::vector<std::string>{"wall", "pointmaze", "pusht", "tabletop-reach", "tabletop-reach-wall"}));
  EXPECT_EQ(std::set<std::string>(tasks.begin(), tasks.end()).size(), tasks.size());  // no name twice
  for (const EnvInfo& e : env_registry())
    for (const TaskInfo& row : e.tasks) {
      SCOPED_TRACE(row.name);
      EXPECT_EQ(&task_info(row.name), &row);
      const auto env = eval_env_make(row.name);
      const EnvSpec& sp = env->spec();
      EXPECT_EQ(sp.name, e.name);  // a task runs on its row's simulator
      EXPECT_EQ(int(row.stats.action_mean.size()), sp.action_dim);
      EXPECT_EQ(int(row.stats.action_std.size()), sp.action_dim);
      EXPECT_EQ(int(row.stats.proprio_mean.size()), sp.proprio_dim);
      EXPECT_EQ(int(row.stats.proprio_std.size()), sp.proprio_dim);
      for (float s : row.stats.action_std) EXPECT_GT(s, 0);
      for (float s : row.stats.proprio_std) EXPECT_GT(s, 0);
      EXPECT_GE(row.dist_dims, 1);
      EXPECT_LE(row.dist_dims, sp.state_dim);
      EXPECT_TRUE(std::isfinite(row.success_dist) && row.success_dist > 0);
      EXPECT_GT(row.budget.episodes, 0);
      EXPECT_GT(row.budget.max_steps, 0);
      EXPECT_GT(row.budget.act_steps, 0);
      EXPECT_GT(row.budget.planner_iterations, 0);
      EXPECT_FALSE(row.probe_targets.empty());
      for (const ProbeTarget& g : row.probe_targets) EXPECT_TRUE(g.index >= 0 && g.index < sp.state_dim) << g.name;
    }
  // the tabletop reach tasks are two configurations of one arm: with and without the wall
  const auto reach = eval_env_make("tabletop-reach"), wall = eval_env_make("tabletop-reach-wall");
  reach->reset(3), wall->reset(3);
  EXPECT_EQ(reach->state().back(), 0.0);  // state's last value: the wall flag
  EXPECT_EQ(wall->state().back(), 1.0);
}

TEST(Registry, UnknownNamesAreOneLineErrorsListingTheNames) {
  const std::string envs = "unknown environment 'nope': expected one of wall, pointmaze, pusht, tabletop";
  EXPECT_EQ(error_of([] { env_make("nope"); }), envs);
  EXPECT_EQ(error_of([] { env_info("nope"); }), envs);
  EXPECT_EQ(error_of([] { data_policy_make("nope", DataPolicyOptions{}); }), envs);
  EXPECT_EQ(error_of([] { data_policy_reference_episodes("nope"); }), envs);
  EXPECT_EQ(error_of([] { eval_task_of_env("nope"); }), envs);
  // a task name is not an environment name and the other way round
  EXPECT_EQ(error_of([] { env_make("tabletop-reach"); }).rfind("unknown environment 'tabletop-reach'", 0), 0u);
  const std::string tasks =
      "unknown evaluation task 'tabletop': expected one of wall, pointmaze, pusht, tabletop-reach, tabletop-reach-wall";
  EXPECT_EQ(error_of([] { task_info("tabletop"); }), tasks);
  EXPECT_EQ(error_of([] { eval_env_make("tabletop"); }), tasks);
}

// The row's success radius is the radius of its Env's success rule: at the goal and 0.9 r from it along the
// first success coordinate the episode succeeds, at 1.1 r it does not. A row with another radius, or success
// coordinates the rule does not use, fails here.
TEST(Registry, SuccessRadiusIsTheEnvsSuccessRule) {
  for (const std::string& name : eval_env_names()) {
    SCOPED_TRACE(name);
    const TaskInfo& row = task_info(name);
    const auto env = eval_env_make(name);
    const EpisodeInit ig = env->sample_init_goal(11);
    const std::vector<double>& g = ig.goal_state;
    for (int k = 0; k < row.dist_dims; ++k) {
      SCOPED_TRACE(k);
      auto at = [&](double offset) {
        std::vector<double> s = g;
        s[std::size_t(k)] += offset;
        env->set_state(s);
        return env->success(g);
      };
      EXPECT_TRUE(at(0));
      EXPECT_TRUE(at(0.9 * row.success_dist));
      EXPECT_FALSE(at(1.1 * row.success_dist));
    }
  }
}

// Each row's goal source works on its Env and gives a goal the Env's success rule accepts.
TEST(Registry, EachRowsGoalSourceWorksOnItsEnv) {
  std::set<GoalSource> seen;
  for (const std::string& name : eval_env_names()) {
    SCOPED_TRACE(name);
    const TaskInfo& row = task_info(name);
    seen.insert(row.goal_source);
    const auto env = eval_env_make(name);
    const EpisodeInit ig = env->sample_init_goal(5);
    switch (row.goal_source) {
      case GoalSource::random_state:  // the sampled goal is a state the Env takes, away from the start
        env->set_state(ig.init_state);
        EXPECT_FALSE(env->success(ig.goal_state));
        env->set_state(ig.goal_state);
        EXPECT_TRUE(env->success(ig.goal_state));
        EXPECT_EQ(env->state(), ig.goal_state);
        break;
      case GoalSource::dset: {
        // a dataset segment: the env's data policy from a state, replayed from the same state, lands on the same
        // goal (the goal source replays recorded actions; f·goal_H = 30 env steps)
        const auto policy = env_info(env->spec().name).data_policy(DataPolicyOptions{});
        env->set_state(ig.init_state);
        policy->begin_episode(*env, 5);
        std::vector<std::vector<double>> actions;
        for (int t = 0; t < 30; ++t) actions.push_back(policy->act(*env)), env->step(actions.back());
        const std::vector<double> goal = env->state();
        env->set_state(ig.init_state);
        for (const auto& a : actions) env->step(a);
        EXPECT_EQ(env->state(), goal);
        EXPECT_TRUE(env->success(goal));
        break;
      }
      case GoalSource::expert: {
        // the expert run for the task's max_steps from the start reaches the sampled goal
        env->set_state(ig.init_state);
        EXPECT_FALSE(env->success(ig.goal_state));
        for (int t = 0; t < row.budget.max_steps; ++t) env->step(env->expert_act(ig.goal_state));
        EXPECT_TRUE(env->success(ig.goal_state));
        break;
      }
    }
  }
  EXPECT_EQ(seen.size(), 3u);  // every goal source is some row's
  // an Env without an expert says so, naming itself
  EXPECT_EQ(error_of([] { env_make("wall")->expert_act(std::vector<double>{1, 2}); }),
            "env wall has no scripted expert (goal_source expert)");
}

}  // namespace
}  // namespace jwm
