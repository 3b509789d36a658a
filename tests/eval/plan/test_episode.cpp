// test_episode.cpp — the evaluation config takes its per-task defaults from the task table
// (eval/envs/registry.h) and nothing else: the paper's budgets and goal sources per task, the expert goal
// source only where a row has the expert, an unknown task named with the expected list. The oracle's
// reference stats (eval/plan/cli.cpp) come from the same rows.
#include <gtest/gtest.h>
#include <yaml-cpp/yaml.h>

#include <string>

#include "base/check.h"
#include "eval/plan/episode.h"
#include "eval/plan/plan_cli.h"

namespace jwm {
namespace {

std::string error_of(const YAML::Node& n) {
  try {
    eval_config_from_yaml(n, "cfg.yaml: eval");
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

TEST(EvalConfigDefaults, AreTheTaskRowsBudgetsAndGoalSources) {
  for (const std::string& name : eval_env_names()) {
    SCOPED_TRACE(name);
    const TaskInfo& row = task_info(name);
    const EvalConfig c = eval_config_defaults(name);
    EXPECT_EQ(c.env, name);
    EXPECT_EQ(c.goal_source, row.goal_source);
    EXPECT_EQ(c.episodes, row.budget.episodes);
    EXPECT_EQ(c.max_steps, row.budget.max_steps);
    EXPECT_EQ(c.act_steps, row.budget.act_steps);
    EXPECT_EQ(c.planner.iterations, row.budget.planner_iterations);
    const NormStats st = plan_reference_stats(name);
    EXPECT_EQ(st.action_mean, row.stats.action_mean);
    EXPECT_EQ(st.proprio_std, row.stats.proprio_std);
    EXPECT_EQ(st.note, "reference DATA_STATS for " + name);
  }
  // the paper's values (App. "Planning Optimization"): Wall's protocol, and Metaworld reach's for the arm
  const EvalConfig w = eval_config_defaults("wall");
  EXPECT_EQ(w.goal_source, GoalSource::random_state);
  EXPECT_EQ(w.episodes, 96);
  EXPECT_EQ(w.max_steps, 30);
  EXPECT_EQ(w.act_steps, 6);
  EXPECT_EQ(w.planner.iterations, 30);
  EXPECT_EQ(eval_config_defaults("pusht").goal_source, GoalSource::dset);
  for (const char* t : {"tabletop-reach", "tabletop-reach-wall"}) {
    const EvalConfig c = eval_config_defaults(t);
    EXPECT_EQ(c.goal_source, GoalSource::expert);
    EXPECT_EQ(c.episodes, 48);
    EXPECT_EQ(c.max_steps, 100);
    EXPECT_EQ(c.act_steps, 3);
    EXPECT_EQ(c.planner.iterations, 15);
  }
}

TEST(EvalConfigDefaults, ExpertGoalsOnlyWhereTheRowHasTheExpert) {
  YAML::Node n;
  n["env"] = "wall", n["goal_source"] = "expert";
  EXPECT_NE(error_of(n).find("cfg.yaml: eval: goal_source expert exists for the tasks with a scripted expert only "
                             "(tabletop-reach, tabletop-reach-wall), not 'wall'"),
            std::string::npos)
      << error_of(n);
  n["env"] = "tabletop-reach-wall";
  EXPECT_EQ(error_of(n), "");
  n["env"] = "tabletop";  // the simulator's name is not a task
  EXPECT_NE(error_of(n).find("key 'env' = 'tabletop': expected one of wall, pointmaze, pusht, tabletop-reach, "
                             "tabletop-reach-wall"),
            std::string::npos)
      << error_of(n);
}

}  // namespace
}  // namespace jwm
