// test_probe_targets.cpp — the per-task probe target table: complete and consistent with the environments' state
// layouts, the block angle read as sin/cos, and one-line errors for an unknown task or another task's data.
#include <gtest/gtest.h>

#include <cmath>
#include <set>

#include "eval/envs/env.h"
#include "eval/probe/probe_targets.h"
#include "tests/test_util.h"

using namespace jwm;

TEST(ProbeTargets, EveryRowMatchesItsEnvironment) {
  std::set<std::string> envs, tasks;
  for (const ProbeTask& t : probe_tasks()) {
    EXPECT_TRUE(tasks.insert(t.task).second) << "task " << t.task << " has two rows";
    envs.insert(t.env);
    const auto env = env_make(t.env);
    EXPECT_EQ(env->spec().state_dim, t.state_dim) << t.task;
    EXPECT_FALSE(t.targets.empty()) << t.task;
    std::set<std::string> names;
    for (const ProbeTarget& g : t.targets) {
      EXPECT_TRUE(names.insert(g.name).second) << t.task << ": target " << g.name << " twice";
      EXPECT_GE(g.index, 0);
      EXPECT_LT(g.index, t.state_dim) << t.task << " " << g.name;
    }
  }
  for (const std::string& e : env_names()) EXPECT_TRUE(envs.count(e)) << "no probe targets for env " << e;
  // the targets, by name
  EXPECT_EQ(probe_task_find("pusht", "pusht", 7).targets.size(), 6u);
  EXPECT_EQ(probe_task_find("pointmaze", "pointmaze", 4).targets.size(), 4u);
  EXPECT_EQ(probe_task_find("", "tabletop", 30).task, "tabletop-reach");
  EXPECT_EQ(probe_task_find("tabletop-reach-wall", "tabletop", 30).targets[2].name, "hand_z");
}

TEST(ProbeTargets, TargetsOfAStateSequence) {
  // Push-T state (7): agent x y, block x y, block angle, agent vx vy; the angle is read as (sin, cos)
  const ProbeTask& t = probe_task_find("", "pusht", 7);
  const std::vector<float> s = {10, 20, 30, 40, 0.5f, 1, 2, /* frame 1 */ 11, 21, 31, 41, 6.0f, 0, 0};
  std::vector<double> y(2 * 6);
  probe_targets_compute(y.data(), t, s.data(), 2, 7);
  const std::vector<double> want = {10, 20, 30, 40, std::sin(0.5), std::cos(0.5),
                                    11, 21, 31, 41, std::sin(6.0), std::cos(6.0)};
  for (std::size_t i = 0; i < y.size(); ++i) EXPECT_NEAR(y[i], want[i], 1e-6) << i;
  // tabletop: the hand's qpos x y z are the first three state values
  const ProbeTask& tt = probe_task_find("tabletop-reach", "tabletop", 30);
  std::vector<float> st(30, 0.f);
  st[0] = 0.1f, st[1] = -0.2f, st[2] = 0.3f, st[29] = 1;
  std::vector<double> yt(3);
  probe_targets_compute(yt.data(), tt, st.data(), 1, 30);
  EXPECT_NEAR(yt[0], 0.1, 1e-7);
  EXPECT_NEAR(yt[1], -0.2, 1e-7);
  EXPECT_NEAR(yt[2], 0.3, 1e-7);
}

TEST(ProbeTargets, BadTaskOrDataIsAOneLineError) {
  std::string e = test::error_of([] { probe_task_find("pushtt", "pusht", 7); });
  EXPECT_NE(e.find("--task 'pushtt': unknown task: expected one of wall, pointmaze, pusht"), std::string::npos) << e;
  e = test::error_of([] { probe_task_find("pusht", "wall", 2); });
  EXPECT_NE(e.find("read from 'pusht' data, but the data's env is 'wall'"), std::string::npos) << e;
  e = test::error_of([] { probe_task_find("", "droid", 0); });
  EXPECT_NE(e.find("no probe targets for env 'droid'"), std::string::npos) << e;
  e = test::error_of([] { probe_task_find("", "wall", 3); });
  EXPECT_NE(e.find("state_dim 3"), std::string::npos) << e;
  const std::vector<float> bad = {NAN, 1};
  std::vector<double> y(2);
  e = test::error_of([&] { probe_targets_compute(y.data(), probe_task_find("", "wall", 2), bad.data(), 1, 2); });
  EXPECT_NE(e.find("not finite"), std::string::npos) << e;
  for (const std::string& m : {e}) EXPECT_EQ(m.find('\n'), std::string::npos);
}
