// test_study_aggregate.cpp — the study's aggregation (trainer/study_aggregate.h, Note [Study statistics]) on a fixed
// study.csv against values computed by hand: the mean and standard error over training seeds in the one-factor
// slice (rows off the baseline of the other axis do not count), evaluation seeds averaged first, the difference to
// the baseline paired by seed with its standard error, the best value and its paired lead, ties, seeds that do not
// pair, the CSV round trip, and the figures findings.md prints. End to end: tests/cli/test_study.sh.
#include <gtest/gtest.h>

#include <cmath>

#include "tests/test_util.h"
#include "trainer/study_aggregate.h"

using namespace jwm;

namespace {

std::vector<StudyAxis> axes() {
  return {{"predictor.depth", {"1", "3"}, "1", "3", "deeper is better"}, {"eval.objective", {"L2", "L1"}, "L2", "L2", ""}};
}

// depth slice (objective L2):   depth 1: seeds 1,2,3 success 0.5 (mean of eval seeds 0.25 and 0.75), 0.25, 0.75
//                                         end_dist 10 (mean of 5 and 15), 20, 30
//                               depth 3: success 0.75, 0.5, 0.75; end_dist 8, 20, 26
// objective slice (depth 1):    L1: success 0.0, 0.25, 0.5
// depth 3 with L1 (in neither slice): success 1.0, so that counting it would show
const char* kCsv =
    "point,cell,predictor.depth,eval.objective,seed,eval_seed,episodes,success,success_se,end_dist,end_dist_se\n"
    "0,0,1,L2,1,1,4,0.250000,0.250000,5.000000,1.000000\n"
    "0,0,1,L2,1,2,4,0.750000,0.250000,15.000000,1.000000\n"
    "0,1,1,L2,2,1,4,0.250000,0.250000,20.000000,1.000000\n"
    "0,2,1,L2,3,1,4,0.750000,0.250000,30.000000,1.000000\n"
    "1,0,1,L1,1,1,4,0.000000,0.000000,40.000000,1.000000\n"
    "1,1,1,L1,2,1,4,0.250000,0.250000,40.000000,1.000000\n"
    "1,2,1,L1,3,1,4,0.500000,0.250000,40.000000,1.000000\n"
    "2,3,3,L2,1,1,4,0.750000,0.250000,8.000000,1.000000\n"
    "2,4,3,L2,2,1,4,0.500000,0.250000,20.000000,1.000000\n"
    "2,5,3,L2,3,1,4,0.750000,0.250000,26.000000,1.000000\n"
    "3,3,3,L1,1,1,4,1.000000,0.000000,1.000000,1.000000\n"
    "3,4,3,L1,2,1,4,1.000000,0.000000,1.000000,1.000000\n"
    "3,5,3,L1,3,1,4,1.000000,0.000000,1.000000,1.000000\n";

const double kSe3 = 0.25 / std::sqrt(3.0);  // sample sd 0.25 over 3 seeds

}  // namespace

TEST(StudyAggregate, MeanAndStandardError) {
  const StudyStat s = study_mean_se({0.5, 0.25, 0.75});
  EXPECT_EQ(s.n, 3);
  EXPECT_DOUBLE_EQ(s.mean, 0.5);
  EXPECT_NEAR(s.se, kSe3, 1e-15);  // n − 1 in the variance: with n the SE would be 0.1179
  const StudyStat one = study_mean_se({0.4});
  EXPECT_DOUBLE_EQ(one.mean, 0.4);
  EXPECT_TRUE(std::isnan(one.se));
  EXPECT_TRUE(std::isnan(study_mean_se({}).mean));
  // paired: the SE of the differences, not of either series
  const StudyStat d = study_paired_diff({0.75, 0.5, 0.75}, {0.5, 0.25, 0.75});
  EXPECT_NEAR(d.mean, 1.0 / 6, 1e-15);
  EXPECT_NEAR(d.se, 1.0 / 12, 1e-15);  // differences 0.25, 0.25, 0: sd sqrt(1/48), over sqrt(3)
}

TEST(StudyAggregate, CsvRoundTrip) {
  const auto rows = study_csv_read(kCsv, axes(), "fixed.csv");
  ASSERT_EQ(rows.size(), 13u);
  EXPECT_EQ(rows[1].eval_seed, 2u);
  EXPECT_EQ(rows[7].values, (std::vector<std::string>{"3", "L2"}));
  EXPECT_EQ(study_csv_write(axes(), rows), kCsv);
  const std::string bad_header = std::string(kCsv).replace(0, 5, "pointx");
  EXPECT_NE(test::error_of([&] { study_csv_read(bad_header, axes(), "fixed.csv"); }).find("fixed.csv: header"),
            std::string::npos);
}

TEST(StudyAggregate, FindingsAgainstHandComputedValues) {
  const auto f = study_findings(axes(), {"success", "end_dist"}, study_csv_read(kCsv, axes(), "fixed.csv"));
  ASSERT_EQ(f.size(), 2u);
  // depth: the L1 rows are off the objective's baseline and do not count
  const StudyAxisFinding& d = f[0];
  ASSERT_EQ(d.values.size(), 2u);
  EXPECT_EQ(d.values[0].metric[0].n, 3);
  EXPECT_NEAR(d.values[0].metric[0].mean, 0.5, 1e-12);
  EXPECT_NEAR(d.values[0].metric[0].se, kSe3, 1e-12);
  EXPECT_NEAR(d.values[1].metric[0].mean, 2.0 / 3, 1e-12);
  EXPECT_NEAR(d.values[1].metric[0].se, std::sqrt(1.0 / 48) / std::sqrt(3.0), 1e-12);
  EXPECT_NEAR(d.values[1].diff[0].mean, 1.0 / 6, 1e-12);
  EXPECT_NEAR(d.values[1].diff[0].se, 1.0 / 12, 1e-12);
  EXPECT_EQ(d.values[0].diff[0].n, 3);
  EXPECT_NEAR(d.values[0].diff[0].mean, 0.0, 1e-15);  // the baseline against itself
  // end_dist: 10, 20, 30 against 8, 20, 26: differences −2, 0, −4
  EXPECT_NEAR(d.values[0].metric[1].mean, 20.0, 1e-12);
  EXPECT_NEAR(d.values[0].metric[1].se, 10.0 / std::sqrt(3.0), 1e-12);
  EXPECT_NEAR(d.values[1].diff[1].mean, -2.0, 1e-12);
  EXPECT_NEAR(d.values[1].diff[1].se, 2.0 / std::sqrt(3.0), 1e-12);
  EXPECT_EQ(d.best, "3");
  EXPECT_EQ(d.runner_up, "1");
  EXPECT_NEAR(d.lead.mean, 1.0 / 6, 1e-12);
  EXPECT_NEAR(d.lead.se, 1.0 / 12, 1e-12);
  EXPECT_TRUE(d.holds);
  // objective: L1 0.0, 0.25, 0.5 against L2 0.5, 0.25, 0.75: differences −0.5, 0, −0.25
  const StudyAxisFinding& o = f[1];
  EXPECT_NEAR(o.values[1].metric[0].mean, 0.25, 1e-12);
  EXPECT_NEAR(o.values[1].diff[0].mean, -0.25, 1e-12);
  EXPECT_NEAR(o.values[1].diff[0].se, kSe3, 1e-12);
  EXPECT_EQ(o.best, "L2");
  EXPECT_TRUE(o.holds);

  const std::string md = study_findings_md("fixed", {"success", "end_dist"}, f);
  EXPECT_NE(md.find("| 1 (baseline) | 3 | 0.5000 ± 0.1443 | — | 20.0000 ± 5.7735 | — |"), std::string::npos) << md;
  EXPECT_NE(md.find("| 3 | 3 | 0.6667 ± 0.0833 | +0.1667 ± 0.0833 (2.0 SE) | 18.0000 ± 5.2915 | -2.0000 ± 1.1547 (1.7 SE) |"),
            std::string::npos) << md;
  EXPECT_NE(md.find("Paper's best: 3. Ours: 3 (lead over 1 +0.1667 ± 0.0833 paired (2.0 SE: separated at 2 SE)). "
                    "Direction holds: **yes**."), std::string::npos) << md;
  const std::string png = study_chart_png(d, {"success", "end_dist"}, 0);
  EXPECT_EQ(png.substr(0, 4), "\x89PNG");
}

TEST(StudyAggregate, UnpairedSeedsAndTies) {
  auto rows = study_csv_read(kCsv, axes(), "fixed.csv");
  rows.erase(rows.begin() + 9);  // depth 3, L2, seed 3: that seed no longer pairs
  const auto f = study_findings(axes(), {"success"}, rows);
  EXPECT_EQ(f[0].values[1].metric[0].n, 2);
  EXPECT_EQ(f[0].values[1].diff[0].n, 2);  // seeds 1 and 2: differences 0.25 and 0.25
  EXPECT_NEAR(f[0].values[1].diff[0].mean, 0.25, 1e-12);
  EXPECT_NEAR(f[0].values[1].diff[0].se, 0.0, 1e-12);
  // every seed equal on both values: a tie, which confirms no direction
  std::vector<StudyRow> tie;
  for (auto r : study_csv_read(kCsv, axes(), "fixed.csv"))
    if (r.values[1] == "L2") r.success = 0, tie.push_back(r);
  const auto t = study_findings(axes(), {"success"}, tie);
  EXPECT_TRUE(t[0].tied);
  EXPECT_FALSE(t[0].holds);
  EXPECT_NE(study_findings_md("tie", {"success"}, t).find("tied with"), std::string::npos);
}
