// study_aggregate.cpp — study.csv, Note [Study statistics], findings.md and the bar charts (OpenCV).
#include "trainer/study_aggregate.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>

#include "base/check.h"

namespace jwm {

const std::vector<std::string>& study_metric_names() {
  static const std::vector<std::string> names{"success", "end_dist"};
  return names;
}

namespace {

bool higher_is_better(const std::string& metric) { return metric == "success"; }

double row_metric(const StudyRow& r, const std::string& m) { return m == "success" ? r.success : r.end_dist; }

std::string num(double x) { return std::isnan(x) ? std::string("n/a") : fmt::format("{:.4f}", x); }

std::vector<std::string> csv_split(const std::string& line) {
  std::vector<std::string> out;
  std::size_t b = 0;
  for (;;) {
    const std::size_t e = line.find(',', b);
    out.push_back(line.substr(b, e == std::string::npos ? std::string::npos : e - b));
    if (e == std::string::npos) return out;
    b = e + 1;
  }
}

// One value per seed: the mean over its evaluation seeds of the rows of `slice`.
std::map<uint64_t, double> per_seed(const std::vector<const StudyRow*>& slice, const std::string& metric) {
  std::map<uint64_t, std::pair<double, int>> acc;
  for (const StudyRow* r : slice) {
    auto& a = acc[r->seed];
    a.first += row_metric(*r, metric), a.second += 1;
  }
  std::map<uint64_t, double> out;
  for (const auto& [s, a] : acc) out[s] = a.first / a.second;
  return out;
}

}  // namespace

StudyStat study_mean_se(const std::vector<double>& x) {
  StudyStat s;
  s.n = int64_t(x.size());
  if (x.empty()) return {0, NAN, NAN};
  double sum = 0;
  for (double v : x) sum += v;
  s.mean = sum / double(x.size());
  if (x.size() < 2) {
    s.se = NAN;
    return s;
  }
  double ss = 0;
  for (double v : x) ss += (v - s.mean) * (v - s.mean);
  s.se = std::sqrt(ss / double(x.size() - 1) / double(x.size()));
  return s;
}

StudyStat study_paired_diff(const std::vector<double>& x, const std::vector<double>& base) {
  JWM_CHECK(x.size() == base.size(), "study: paired difference of {} and {} values", x.size(), base.size());
  std::vector<double> d(x.size());
  for (std::size_t i = 0; i < x.size(); ++i) d[i] = x[i] - base[i];
  return study_mean_se(d);
}

std::string study_csv_write(const std::vector<StudyAxis>& axes, const std::vector<StudyRow>& rows) {
  std::string out = "point,cell";
  for (const auto& a : axes) out += "," + a.key;
  out += ",seed,eval_seed,episodes,success,success_se,end_dist,end_dist_se\n";
  for (const auto& r : rows) {
    out += fmt::format("{},{}", r.point, r.cell);
    for (const auto& v : r.values) out += "," + v;
    out += fmt::format(",{},{},{},{:.6f},{:.6f},{:.6f},{:.6f}\n", r.seed, r.eval_seed, r.episodes, r.success,
                       r.success_se, r.end_dist, r.end_dist_se);
  }
  return out;
}

std::vector<StudyRow> study_csv_read(const std::string& text, const std::vector<StudyAxis>& axes,
                                     const std::string& where) {
  std::istringstream in(text);
  std::string line;
  std::vector<StudyRow> rows;
  const std::size_t na = axes.size(), cols = na + 9;
  std::getline(in, line);
  {
    const std::string want = study_csv_write(axes, {});
    JWM_CHECK(line + "\n" == want, "{}: header '{}': expected '{}'", where, line, want.substr(0, want.size() - 1));
  }
  for (int lineno = 2; std::getline(in, line); ++lineno) {
    if (line.empty()) continue;
    const auto f = csv_split(line);
    JWM_CHECK(f.size() == cols, "{}: line {}: {} fields, expected {}", where, lineno, f.size(), cols);
    StudyRow r;
    try {
      std::size_t i = 0;
      r.point = std::stoll(f[i++]), r.cell = std::stoll(f[i++]);
      for (std::size_t a = 0; a < na; ++a) r.values.push_back(f[i++]);
      r.seed = std::stoull(f[i++]), r.eval_seed = std::stoull(f[i++]), r.episodes = std::stoll(f[i++]);
      r.success = std::stod(f[i++]), r.success_se = std::stod(f[i++]);
      r.end_dist = std::stod(f[i++]), r.end_dist_se = std::stod(f[i++]);
    } catch (const std::exception&) {
      JWM_FAIL("{}: line {}: '{}': expected integers and numbers in the numeric columns", where, lineno, line);
    }
    rows.push_back(std::move(r));
  }
  return rows;
}

std::vector<StudyAxisFinding> study_findings(const std::vector<StudyAxis>& axes, const std::vector<std::string>& metrics,
                                             const std::vector<StudyRow>& rows) {
  JWM_CHECK(!metrics.empty(), "study: no metric to aggregate");
  std::vector<StudyAxisFinding> out;
  for (std::size_t a = 0; a < axes.size(); ++a) {
    const StudyAxis& ax = axes[a];
    // the one-factor slice: every other axis at its baseline
    std::map<std::string, std::vector<const StudyRow*>> by_value;
    for (const auto& r : rows) {
      bool in = true;
      for (std::size_t b = 0; b < axes.size(); ++b)
        if (b != a && r.values[b] != axes[b].baseline) in = false;
      if (in) by_value[r.values[a]].push_back(&r);
    }
    StudyAxisFinding f;
    f.axis = ax;
    // per metric, per value: seed -> value
    std::vector<std::map<std::string, std::map<uint64_t, double>>> seeds(metrics.size());
    for (std::size_t m = 0; m < metrics.size(); ++m)
      for (const auto& v : ax.values) seeds[m][v] = per_seed(by_value[v], metrics[m]);
    auto paired = [&](std::size_t m, const std::string& v, const std::string& b) {
      std::vector<double> x, y;
      for (const auto& [s, xv] : seeds[m][v])
        if (auto it = seeds[m][b].find(s); it != seeds[m][b].end()) x.push_back(xv), y.push_back(it->second);
      return study_paired_diff(x, y);
    };
    for (const auto& v : ax.values) {
      StudyValueFinding vf;
      vf.value = v;
      for (std::size_t m = 0; m < metrics.size(); ++m) {
        std::vector<double> x;
        for (const auto& [s, xv] : seeds[m][v]) x.push_back(xv);
        vf.metric.push_back(study_mean_se(x));
        vf.diff.push_back(paired(m, v, ax.baseline));
      }
      f.values.push_back(std::move(vf));
    }
    // best and runner-up by the primary metric's mean (ties: the earlier value)
    const bool hi = higher_is_better(metrics[0]);
    std::vector<std::size_t> order;
    for (std::size_t i = 0; i < f.values.size(); ++i)
      if (f.values[i].metric[0].n > 0) order.push_back(i);
    std::stable_sort(order.begin(), order.end(), [&](std::size_t i, std::size_t j) {
      const double x = f.values[i].metric[0].mean, y = f.values[j].metric[0].mean;
      return hi ? x > y : x < y;
    });
    if (!order.empty()) f.best = f.values[order[0]].value;
    if (order.size() > 1) {
      f.runner_up = f.values[order[1]].value;
      f.lead = paired(0, f.best, f.runner_up);
    } else {
      f.lead = {0, NAN, NAN};
    }
    // equal means (e.g. every seed 0 % success) order nothing: a tie never confirms the paper
    f.tied = order.size() > 1 && f.values[order[0]].metric[0].mean == f.values[order[1]].metric[0].mean;
    f.holds = !ax.paper_best.empty() && f.best == ax.paper_best && !f.tied;
    out.push_back(std::move(f));
  }
  return out;
}

std::string study_findings_md(const std::string& title, const std::vector<std::string>& metrics,
                              const std::vector<StudyAxisFinding>& findings) {
  std::string md = fmt::format("# Study {}\n\nMean ± standard error over training seeds; Δ is the difference to the "
                               "baseline value paired by seed, with its standard error and |Δ|/SE "
                               "(docs/studies.md, Note [Study statistics]).\n",
                               title);
  for (const auto& f : findings) {
    md += fmt::format("\n## {}\n\n", f.axis.key);
    if (!f.axis.paper.empty()) md += fmt::format("Paper: {}\n\n", f.axis.paper);
    md += "| value | seeds |";
    for (const auto& m : metrics) md += fmt::format(" {} | Δ {} vs baseline |", m, m);
    md += "\n|---|---|";
    for (std::size_t i = 0; i < metrics.size(); ++i) md += "---|---|";
    md += "\n";
    for (const auto& v : f.values) {
      md += fmt::format("| {}{} | {} |", v.value, v.value == f.axis.baseline ? " (baseline)" : "", v.metric[0].n);
      for (std::size_t m = 0; m < metrics.size(); ++m) {
        md += fmt::format(" {} ± {} |", num(v.metric[m].mean), num(v.metric[m].se));
        if (v.value == f.axis.baseline) {
          md += " — |";
        } else {
          const StudyStat& d = v.diff[m];
          const double z = d.se > 0 ? std::fabs(d.mean) / d.se : NAN;
          md += fmt::format(" {} ± {} ({} SE) |", d.n ? fmt::format("{:+.4f}", d.mean) : "n/a", num(d.se),
                            std::isnan(z) ? std::string("n/a") : fmt::format("{:.1f}", z));
        }
      }
      md += "\n";
    }
    const double z = f.lead.se > 0 ? std::fabs(f.lead.mean) / f.lead.se : NAN;
    const std::string margin =
        f.runner_up.empty() ? std::string("one value only")
        : f.tied            ? fmt::format("tied with {}: no direction can be read", f.runner_up)
                            : fmt::format("lead over {} {:+.4f} ± {} paired ({} SE: {})", f.runner_up, f.lead.mean, num(f.lead.se),
                          std::isnan(z) ? std::string("n/a") : fmt::format("{:.1f}", z),
                          !std::isnan(z) && z >= 2 ? "separated at 2 SE" : "not separated at 2 SE; more seeds needed");
    if (f.axis.paper_best.empty())
      md += fmt::format("\nBest {}: {} ({}). The spec states no direction.\n", metrics[0], f.best, margin);
    else
      md += fmt::format("\nPaper's best: {}. Ours: {} ({}). Direction holds: **{}**.\n", f.axis.paper_best, f.best,
                        margin, f.holds ? "yes" : "no");
  }
  return md;
}

std::string study_chart_png(const StudyAxisFinding& f, const std::vector<std::string>& metrics, std::size_t m) {
  JWM_CHECK(m < metrics.size(), "study: chart of metric {} of {}", m, metrics.size());
  const int bw = 90, gap = 30, left = 70, top = 50, plot_h = 300, bottom = 60;
  const int n = int(f.values.size());
  const std::string title = fmt::format("{}: {} (mean +- SE over seeds)", f.axis.key, metrics[m]);
  int base_line = 0;
  const int title_w = cv::getTextSize(title, cv::FONT_HERSHEY_SIMPLEX, 0.55, 1, &base_line).width;
  const int w = std::max(left + n * (bw + gap) + gap, left + title_w + 20), h = top + plot_h + bottom;
  cv::Mat img(h, w, CV_8UC3, cv::Scalar(255, 255, 255));
  double ymax = metrics[m] == "success" ? 1.0 : 0.0;
  for (const auto& v : f.values) {
    const StudyStat& s = v.metric[m];
    if (s.n) ymax = std::max(ymax, s.mean + (std::isnan(s.se) ? 0 : s.se));
  }
  if (ymax <= 0) ymax = 1;
  if (metrics[m] != "success") ymax *= 1.1;
  auto y_of = [&](double v) { return top + plot_h - int(std::lround(std::clamp(v / ymax, 0.0, 1.0) * plot_h)); };
  const cv::Scalar black(0, 0, 0), grid(220, 220, 220);
  const auto font = cv::FONT_HERSHEY_SIMPLEX;
  for (int k = 0; k <= 4; ++k) {
    const double v = ymax * k / 4;
    const int y = y_of(v);
    cv::line(img, {left, y}, {w - gap / 2, y}, grid, 1);
    cv::putText(img, fmt::format("{:.2f}", v), {5, y + 5}, font, 0.45, black, 1, cv::LINE_AA);
  }
  cv::line(img, {left, top}, {left, top + plot_h}, black, 1);
  cv::line(img, {left, top + plot_h}, {w - gap / 2, top + plot_h}, black, 1);
  cv::putText(img, title, {left, 28}, font, 0.55, black, 1, cv::LINE_AA);
  for (int i = 0; i < n; ++i) {
    const StudyValueFinding& v = f.values[std::size_t(i)];
    const StudyStat& s = v.metric[m];
    const int x0 = left + gap + i * (bw + gap);
    const bool base = v.value == f.axis.baseline;
    if (s.n) {
      cv::rectangle(img, {x0, y_of(s.mean)}, {x0 + bw, top + plot_h}, base ? cv::Scalar(150, 90, 40) : cv::Scalar(210, 160, 110),
                    cv::FILLED);
      if (!std::isnan(s.se)) {
        const int xc = x0 + bw / 2, y1 = y_of(s.mean - s.se), y2 = y_of(s.mean + s.se);
        cv::line(img, {xc, y1}, {xc, y2}, black, 2);
        cv::line(img, {xc - 10, y1}, {xc + 10, y1}, black, 2);
        cv::line(img, {xc - 10, y2}, {xc + 10, y2}, black, 2);
      }
    }
    std::string label = v.value.size() > 14 ? v.value.substr(v.value.size() - 14) : v.value;
    cv::putText(img, label, {x0, top + plot_h + 20}, font, 0.45, black, 1, cv::LINE_AA);
    if (s.n) cv::putText(img, fmt::format("{:.3f}", s.mean), {x0, top + plot_h + 40}, font, 0.45, black, 1, cv::LINE_AA);
  }
  std::vector<uchar> png;
  JWM_CHECK(cv::imencode(".png", img, png), "study: cannot encode the chart of {}", f.axis.key);
  return std::string(png.begin(), png.end());
}

}  // namespace jwm
