// study_aggregate.h — a study's table and what it shows (docs/studies.md "Outputs"): study.csv, the per-axis
// statistics over training seeds with the paired difference against the baseline, findings.md, the bar charts.
// defines: StudyAxis, StudyRow, StudyStat, StudyValueFinding, StudyAxisFinding, study_metric_names, study_mean_se,
//          study_paired_diff, study_csv_write, study_csv_read, study_findings, study_findings_md, study_chart_png
//
// Note [Study statistics]: the unit of replication is the training seed. A row of study.csv is one (grid point,
// training seed, evaluation seed); a seed's value of a metric is the mean of its rows over the evaluation seeds.
// For axis A and value v the seeds' values are taken where every other axis is at its baseline (the one-factor
// slice through the baseline; with one axis that is the whole grid), and reported as mean ± standard error (sample
// standard deviation, n − 1, over √n). The difference against the baseline value b is paired by seed: d_s =
// x_s(v) − x_s(b), mean ± SE of the d_s — the seed's shared initialisation and data order cancel, so the paired SE
// is usually well below the two unpaired ones combined. Only seeds present for both values pair. SE needs two
// seeds: with one it is NaN, printed "n/a".
#pragma once
#include <cstdint>
#include <string>
#include <vector>

namespace jwm {

struct StudyAxis {
  std::string key;                  // dotted config key: predictor.depth, or eval.<key> for an evaluation key
  std::vector<std::string> values;  // each value as its YAML scalar text (what study.csv holds)
  std::string baseline;             // one of values: the pairing reference
  std::string paper_best;           // the value the paper finds best ("" when the spec states no direction)
  std::string paper;                // the paper's statement, quoted in findings.md
};

struct StudyRow {
  int64_t point = 0;                // grid point (axis values in grid order)
  int64_t cell = 0;                 // the training cell (docs/studies.md "Cells")
  std::vector<std::string> values;  // one per axis
  uint64_t seed = 0, eval_seed = 0;
  int64_t episodes = 0;
  double success = 0, success_se = 0, end_dist = 0, end_dist_se = 0;
};

struct StudyStat {
  int64_t n = 0;
  double mean = 0, se = 0;  // se NaN for n < 2; mean NaN for n = 0
};

// The metrics a study may name; the first named is the primary one (direction, charts' order). Higher is better
// for success, lower for end_dist.
const std::vector<std::string>& study_metric_names();

StudyStat study_mean_se(const std::vector<double>& x);
// x[i] − base[i], paired by index (both sized alike)
StudyStat study_paired_diff(const std::vector<double>& x, const std::vector<double>& base);

// study.csv: header point,cell,<axis keys>,seed,eval_seed,episodes,success,success_se,end_dist,end_dist_se; rows in
// the order given, numbers with fixed decimals (byte-identical for identical results).
std::string study_csv_write(const std::vector<StudyAxis>& axes, const std::vector<StudyRow>& rows);
// Inverse of study_csv_write; the header must name these axes. Errors name `where` and the line.
std::vector<StudyRow> study_csv_read(const std::string& text, const std::vector<StudyAxis>& axes,
                                     const std::string& where);

struct StudyValueFinding {
  std::string value;
  std::vector<StudyStat> metric;  // per metric (the study's order): mean ± SE over seeds
  std::vector<StudyStat> diff;    // per metric: value − baseline, paired by seed
};

struct StudyAxisFinding {
  StudyAxis axis;
  std::vector<StudyValueFinding> values;  // in the axis's order
  std::string best;                       // best mean of the primary metric
  std::string runner_up;                  // second best ("" with one value)
  StudyStat lead;                         // best − runner_up on the primary metric, paired (sign: best is better)
  bool tied = false;                      // best and runner_up have equal means
  bool holds = false;                     // best == axis.paper_best, not tied
};

// Note [Study statistics]. metrics: names from study_metric_names().
std::vector<StudyAxisFinding> study_findings(const std::vector<StudyAxis>& axes, const std::vector<std::string>& metrics,
                                             const std::vector<StudyRow>& rows);
// findings.md: one section per axis (the paper's statement, a table of value, n, each metric's mean ± SE, its
// paired difference to the baseline with its SE and |d|/SE, whether the direction holds and by what margin).
std::string study_findings_md(const std::string& title, const std::vector<std::string>& metrics,
                              const std::vector<StudyAxisFinding>& findings);
// A bar chart of metric m (index into metrics) per value with ±1 SE error bars, baseline bar darker; PNG bytes.
std::string study_chart_png(const StudyAxisFinding& f, const std::vector<std::string>& metrics, std::size_t m);

}  // namespace jwm
