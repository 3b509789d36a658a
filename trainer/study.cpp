// study.cpp — `jwm study` (trainer/study.h, docs/studies.md): the spec, its cells, and the runner that trains and
// evaluates them as child processes (Note [Study cells]).
//
// Why child processes rather than training in-process: each cell's training is then literally `jwm train` under
// the launcher (mpirun locally, srun in a Slurm allocation), with its own rank count, MPI world and memory; a cell
// that fails or is killed takes no other cell's state with it, and the runner itself needs no MPI.
#include "trainer/study.h"

#include <fmt/format.h>
#include <fcntl.h>
#include <sys/file.h>
#include <sys/wait.h>
#include <unistd.h>
#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cstring>
#include <cstdio>
#include <filesystem>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>

#include "base/check.h"
#include "base/file_atomic.h"
#include "base/file_identity.h"
#include "base/sha256.h"
#include "base/stop_signals.h"
#include "base/subprocess.h"
#include "data/checkpoint.h"
#include "data/feature_cache.h"
#include "eval/plan/episode.h"
#include "eval/plan/evaluate.h"
#include "eval/plan/plan_cli.h"
#include "model/config.h"
#include "trainer/run_config.h"
#include "trainer/train.h"

namespace jwm {

namespace fs = std::filesystem;

namespace {

void check_keys(const YAML::Node& m, const std::vector<std::string>& known, const std::string& where) {
  JWM_CHECK(m.IsMap(), "{}: expected a mapping", where);
  for (const auto& kv : m) {
    const std::string k = config_key(kv.first, where);
    JWM_CHECK(std::find(known.begin(), known.end(), k) != known.end(), "{}: unknown key '{}' (closest valid key: '{}')",
              where, k, config_closest_key(k, known));
  }
}

// A value as study.csv and `--set key=value` carry it: a plain YAML scalar, one line, no comma (a CSV field).
std::string scalar_text(const YAML::Node& v, const std::string& where) {
  JWM_CHECK(v.IsScalar(), "{}: expected a scalar value (number, word or path), got {}", where,
            v.IsSequence() ? "a list" : v.IsMap() ? "a mapping" : "nothing");
  const std::string s = v.Scalar();
  JWM_CHECK(!s.empty() && s.find_first_of(",\n\r\"") == std::string::npos,
            "{}: value '{}': expected a non-empty value without commas, quotes or line breaks", where, s);
  return s;
}

std::vector<uint64_t> seed_list(const YAML::Node& n, const std::string& where) {
  JWM_CHECK(n && n.IsSequence() && n.size() > 0, "{}: expected a non-empty list of seeds", where);
  std::vector<uint64_t> out;
  std::set<uint64_t> seen;
  for (const auto& v : n) {
    const std::string s = scalar_text(v, where);
    // digits only (stoull would take '-1' as 2^64 - 1), no leading zero, below 2^64
    const bool digits = s.find_first_not_of("0123456789") == std::string::npos && (s == "0" || s[0] != '0');
    uint64_t x = 0;
    bool fits = digits && s.size() <= 20;
    if (fits) {
      try {
        x = std::stoull(s);
      } catch (const std::out_of_range&) {
        fits = false;
      }
    }
    JWM_CHECK(fits, "{}: seed '{}': expected a non-negative decimal integer below 2^64", where, s);
    JWM_CHECK(seen.insert(x).second, "{}: seed {} appears twice: expected distinct seeds", where, x);
    out.push_back(x);
  }
  return out;
}

// The `set` mappings of a spec: dotted key -> scalar, as key=value.
std::vector<std::string> set_list(const YAML::Node& n, const std::string& where) {
  std::vector<std::string> out;
  if (!n || n.IsNull()) return out;
  JWM_CHECK(n.IsMap(), "{}: expected a mapping of key: value", where);
  for (const auto& kv : n) {
    const std::string k = config_key(kv.first, where);
    out.push_back(k + "=" + scalar_text(kv.second, where + ": " + k));
  }
  return out;
}

bool is_eval_key(const std::string& k) { return k.rfind("eval.", 0) == 0; }

std::string cell_where(const StudySpec& s, const StudyPoint& p) {
  std::string w = s.path + ": grid point (";
  for (std::size_t a = 0; a < s.axes.size(); ++a) w += (a ? ", " : "") + s.axes[a].key + "=" + p.values[a];
  return w + ")";
}

}  // namespace

namespace {

// One entry of the spec's `axes`: its key is new (`keys` collects them), not a seed, not in the spec's `set`.
StudyAxis study_axis_parse(const YAML::Node& a, const std::string& path, std::size_t i,
                           const std::vector<std::string>& sets, std::set<std::string>& keys) {
  const std::string where = fmt::format("{}: axes[{}]", path, i);
  check_keys(a, {"key", "values", "baseline", "paper_best", "paper"}, where);
  StudyAxis ax;
  JWM_CHECK(a["key"], "{}: missing key 'key' (a dotted config key: section.key, or eval.key)", where);
  ax.key = scalar_text(a["key"], where + ": key");
  const std::string aw = fmt::format("{}: axis '{}'", path, ax.key);
  const auto dot = ax.key.find('.');
  JWM_CHECK(dot != std::string::npos && dot > 0 && dot + 1 < ax.key.size(),
            "{}: expected a dotted key section.key (or eval.key)", aw);
  JWM_CHECK(ax.key != "training.seed", "{}: training seeds are the spec's 'seeds', not an axis", aw);
  JWM_CHECK(ax.key != "eval.seed" && ax.key != "eval.episodes",
            "{}: evaluation seeds and episodes are evaluation.seeds and evaluation.episodes, not an axis", aw);
  JWM_CHECK(keys.insert(ax.key).second, "{}: appears twice in axes", aw);
  for (const auto& kv : sets)
    JWM_CHECK(kv.substr(0, kv.find('=')) != ax.key, "{}: also in the spec's set: give it in one place", aw);
  JWM_CHECK(a["values"] && a["values"].IsSequence() && a["values"].size() > 0,
            "{}: values: expected a non-empty list", aw);
  for (const auto& v : a["values"]) {
    const std::string t = scalar_text(v, aw + ": values");
    JWM_CHECK(std::find(ax.values.begin(), ax.values.end(), t) == ax.values.end(),
              "{}: value {} appears twice", aw, t);
    ax.values.push_back(t);
  }
  ax.baseline = a["baseline"] ? scalar_text(a["baseline"], aw + ": baseline") : ax.values[0];
  JWM_CHECK(std::find(ax.values.begin(), ax.values.end(), ax.baseline) != ax.values.end(),
            "{}: baseline {}: expected one of its values", aw, ax.baseline);
  if (a["paper_best"]) {
    ax.paper_best = scalar_text(a["paper_best"], aw + ": paper_best");
    JWM_CHECK(std::find(ax.values.begin(), ax.values.end(), ax.paper_best) != ax.values.end(),
              "{}: paper_best {}: expected one of its values", aw, ax.paper_best);
  }
  if (a["paper"]) {
    JWM_CHECK(a["paper"].IsScalar(), "{}: paper: expected text", aw);
    ax.paper = a["paper"].Scalar();
    config_check_text(ax.paper, aw, "paper");
    std::replace(ax.paper.begin(), ax.paper.end(), '\n', ' ');
  }
  return ax;
}

// The spec's optional `train` section: the rank count of every cell's `jwm train` (s.ranks keeps its default
// without it).
void study_train_parse(const YAML::Node& t, const std::string& path, StudySpec& s) {
  if (!t) return;
  check_keys(t, {"ranks"}, path + ": train");
  if (!t["ranks"]) return;
  const std::string r = scalar_text(t["ranks"], path + ": train: ranks");
  JWM_CHECK(r.find_first_not_of("0123456789") == std::string::npos && r.size() <= 4 && r[0] != '0',
            "{}: train: ranks '{}': expected an integer in [1, 4096]", path, r);
  s.ranks = std::stoi(r);
  JWM_CHECK(s.ranks >= 1 && s.ranks <= 4096, "{}: train: ranks {}: expected an integer in [1, 4096]", path, s.ranks);
}

// The spec's `evaluation` section; axis_keys: the axes' keys (an evaluation key is given in one place only).
void study_evaluation_parse(const YAML::Node& e, const std::string& path, const std::set<std::string>& axis_keys,
                            StudySpec& s) {
  JWM_CHECK(e, "{}: missing section 'evaluation' (episodes, seeds, set)", path);
  check_keys(e, {"episodes", "seeds", "set"}, path + ": evaluation");
  JWM_CHECK(e["episodes"], "{}: evaluation: missing key 'episodes'", path);
  const std::string n = scalar_text(e["episodes"], path + ": evaluation: episodes");
  JWM_CHECK(n.find_first_not_of("0123456789") == std::string::npos && n[0] != '0' && n.size() <= 8,
            "{}: evaluation: episodes '{}': expected an integer in [1, 99999999]", path, n);
  s.episodes = std::stoll(n);
  s.eval_seeds = e["seeds"] ? seed_list(e["seeds"], path + ": evaluation: seeds") : std::vector<uint64_t>{1};
  s.eval_sets = set_list(e["set"], path + ": evaluation: set");
  for (const auto& kv : s.eval_sets) {
    const std::string k = kv.substr(0, kv.find('='));
    JWM_CHECK(k != "seed" && k != "episodes", "{}: evaluation: set: '{}' is evaluation.{}s", path, k,
              k == "seed" ? "seed" : "episode");
    JWM_CHECK(!axis_keys.count("eval." + k), "{}: evaluation: set: '{}' is also the axis eval.{}: give it in one place",
              path, k, k);
  }
}

// The spec's optional `metrics`: known names, each once; without it, every metric.
std::vector<std::string> study_metrics_parse(const YAML::Node& m, const std::string& path) {
  if (!m) return study_metric_names();
  JWM_CHECK(m.IsSequence() && m.size() > 0, "{}: metrics: expected a non-empty list", path);
  std::vector<std::string> out;
  for (const auto& v : m) {
    const std::string t = scalar_text(v, path + ": metrics");
    const auto& known = study_metric_names();
    JWM_CHECK(std::find(known.begin(), known.end(), t) != known.end(), "{}: metrics: unknown metric '{}' (closest: '{}')",
              path, t, config_closest_key(t, known));
    JWM_CHECK(std::find(out.begin(), out.end(), t) == out.end(), "{}: metrics: '{}' appears twice", path, t);
    out.push_back(t);
  }
  return out;
}

// Grid point p (row-major over the axes, the last axis fastest): its values and the train and eval overrides.
StudyPoint study_point_make(const StudySpec& s, std::size_t p) {
  StudyPoint pt;
  std::size_t rest = p;
  std::vector<std::size_t> idx(s.axes.size());
  for (std::size_t a = s.axes.size(); a-- > 0;) idx[a] = rest % s.axes[a].values.size(), rest /= s.axes[a].values.size();
  pt.train_sets = s.sets, pt.eval_sets = s.eval_sets;
  for (std::size_t a = 0; a < s.axes.size(); ++a) {
    const std::string& v = s.axes[a].values[idx[a]];
    pt.values.push_back(v);
    if (is_eval_key(s.axes[a].key)) pt.eval_sets.push_back(s.axes[a].key.substr(5) + "=" + v);
    else pt.train_sets.push_back(s.axes[a].key + "=" + v);
  }
  return pt;
}

// The grid, every point checked as `jwm train` and `jwm eval` will check it, before anything runs: fills points
// and cells (one per distinct training config: points that train the same config share a cell) and returns the
// study hash over the canonical spec, every evaluation config and every cell's config hash, in that order.
std::string study_grid_expand(const StudySpec& s, const YAML::Node& root, std::vector<StudyPoint>& points,
                              std::vector<StudyCell>& cells) {
  std::size_t npoints = 1;
  for (const auto& a : s.axes) {
    JWM_CHECK(npoints <= 100000 / a.values.size(), "{}: the grid has over 100000 points", s.path);
    npoints *= a.values.size();
  }
  std::map<std::string, FeatureCacheInfo> caches;  // cache path -> its header, read once
  std::map<std::string, std::size_t> cell_of_hash;
  Sha256 h;
  const std::string canon = YAML::Dump(root);
  h.update(canon.data(), canon.size());
  points.clear(), cells.clear();
  for (std::size_t p = 0; p < npoints; ++p) {
    StudyPoint pt = study_point_make(s, p);
    const std::string where = cell_where(s, pt);
    RunConfig rc;
    try {
      rc = run_config_from_yaml(run_config_yaml(s.base, pt.train_sets), s.base);
    } catch (const Error& e) {
      JWM_FAIL("{}: {}", where, e.what());
    }
    if (!caches.count(rc.cache)) {
      try {
        caches.emplace(rc.cache, FeatureCacheReader(rc.cache).info());
      } catch (const Error& e) {
        JWM_FAIL("{}: data.cache: {}", where, e.what());
      }
    }
    const FeatureCacheInfo& info = caches.at(rc.cache);
    try {
      train_check_cache(info, rc);
      run_config_memory_check(rc, s.ranks);
    } catch (const Error& e) {
      JWM_FAIL("{}: {}", where, e.what());
    }
    // the evaluation, as `jwm eval --config base --set ...` will read it
    YAML::Node en = plan_load_eval_section(s.base, pt.eval_sets);
    pt.env = en["env"] ? en["env"].Scalar() : info.env;
    for (uint64_t es : s.eval_seeds) {
      YAML::Node n = YAML::Clone(en);
      n["env"] = pt.env, n["episodes"] = s.episodes, n["seed"] = es;
      const EvalConfig ec = eval_config_from_yaml(n, where + ": evaluation");
      const std::string ej = eval_config_to_json(ec).dump();
      h.update(ej.data(), ej.size());
    }
    for (uint64_t seed : s.seeds) {
      std::vector<std::string> sets = pt.train_sets;
      sets.push_back(fmt::format("training.seed={}", seed));
      RunConfig rs = run_config_from_yaml(run_config_yaml(s.base, sets), s.base);
      const std::string ch = run_config_hash(rs);
      if (!cell_of_hash.count(ch)) {
        StudyCell c;
        c.point = p, c.seed = seed, c.train_sets = sets, c.config_hash = ch, c.epochs = rs.optim.epochs;
        c.run_dir = "runs/" + ch.substr(0, 16);
        cell_of_hash[ch] = cells.size();
        cells.push_back(std::move(c));
        h.update(ch.data(), ch.size());
      }
    }
    points.push_back(std::move(pt));
  }
  return sha256_hex(h.digest());
}

}  // namespace

StudySpec study_spec_load(const std::string& path, std::vector<StudyPoint>& points, std::vector<StudyCell>& cells) {
  StudySpec s;
  s.path = path;
  const YAML::Node root = config_load_yaml(path);
  check_keys(root, {"name", "base", "set", "axes", "seeds", "train", "evaluation", "metrics"}, path);
  s.name = root["name"] ? scalar_text(root["name"], path + ": name") : fs::path(path).stem().string();
  JWM_CHECK(root["base"], "{}: missing key 'base' (the base run config)", path);
  s.base = scalar_text(root["base"], path + ": base");
  s.sets = set_list(root["set"], path + ": set");
  for (const auto& kv : s.sets)
    JWM_CHECK(!is_eval_key(kv), "{}: set: '{}': evaluation keys go in evaluation.set", path, kv.substr(0, kv.find('=')));
  JWM_CHECK(root["axes"] && root["axes"].IsSequence() && root["axes"].size() > 0,
            "{}: axes: expected a non-empty list of {{key, values, baseline, paper_best, paper}}", path);
  std::set<std::string> keys;  // the axes' keys
  for (std::size_t i = 0; i < root["axes"].size(); ++i)
    s.axes.push_back(study_axis_parse(root["axes"][i], path, i, s.sets, keys));
  s.seeds = seed_list(root["seeds"], path + ": seeds");
  study_train_parse(root["train"], path, s);
  study_evaluation_parse(root["evaluation"], path, keys, s);
  s.metrics = study_metrics_parse(root["metrics"], path);
  s.hash = study_grid_expand(s, root, points, cells);
  return s;
}

namespace {

std::string exe_path() {
  std::error_code ec;
  const fs::path p = fs::read_symlink("/proc/self/exe", ec);
  JWM_CHECK(!ec, "study: cannot find the jwm executable (/proc/self/exe): {}: give --jwm", ec.message());
  return p.string();
}

std::string last_line(const std::string& path) {
  std::string text;
  try {
    text = file_read_all("log", path);
  } catch (const std::exception&) {
    return "(no log)";
  }
  // the child's own error line if it printed one (mpirun ends a failed job with a banner of dashes), else the
  // last line with a word in it
  std::istringstream in(text);
  std::string line, error, last = "(empty log)";
  while (std::getline(in, line)) {
    if (line.find("jwm: error:") != std::string::npos) error = line;
    if (std::any_of(line.begin(), line.end(), [](unsigned char c) { return std::isalnum(c); })) last = line;
  }
  return error.empty() ? last : error;
}

// DIR/study.lock: the array tasks of one study start and finish together, so the two writes they share — the
// claim of DIR and the aggregated outputs — are made under an exclusive flock (released when closed or at death).
class StudyLock {
 public:
  explicit StudyLock(const std::string& out) {
    const std::string p = (fs::path(out) / "study.lock").string();
    fd_ = ::open(p.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
    JWM_CHECK(fd_ >= 0, "{}: cannot open: {}", p, std::strerror(errno));
    while (::flock(fd_, LOCK_EX) != 0) JWM_CHECK(errno == EINTR, "{}: cannot lock: {}", p, std::strerror(errno));
  }
  ~StudyLock() { ::close(fd_); }
  StudyLock(const StudyLock&) = delete;
  StudyLock& operator=(const StudyLock&) = delete;

 private:
  int fd_ = -1;
};

// A stop signal arrived and the child it was passed to has ended: like `jwm train`, the study stops with exit 0.
struct StudyStopped {
  std::string message;
};

struct Runner {
  const StudyOptions& o;
  StudySpec spec;
  std::vector<StudyPoint> points;
  std::vector<StudyCell> cells;
  std::vector<std::string> launcher;
  std::string jwm;
  int trained = 0, evaluated = 0;

  std::string dir(const std::string& rel) const { return (fs::path(o.out) / rel).string(); }
  std::string eval_dir(std::size_t p, uint64_t seed, uint64_t es) const {
    return dir(fmt::format("evals/p{:04d}-s{}-e{}", p, seed, es));
  }
  std::size_t cell_of(std::size_t p, uint64_t seed) const {
    std::vector<std::string> sets = points[p].train_sets;
    sets.push_back(fmt::format("training.seed={}", seed));
    for (std::size_t c = 0; c < cells.size(); ++c)
      if (cells[c].train_sets == sets) return c;
    // same config through another point's sets (an axis value equal to the base's)
    const std::string ch = run_config_hash(run_config_from_yaml(run_config_yaml(spec.base, sets), spec.base));
    for (std::size_t c = 0; c < cells.size(); ++c)
      if (cells[c].config_hash == ch) return c;
    JWM_FAIL("study: no cell for point {} seed {}", p, seed);
  }
  std::string cell_name(std::size_t c) const {
    return fmt::format("cell {} ({}seed {})", c, [&] {
      std::string w;
      for (std::size_t a = 0; a < spec.axes.size(); ++a)
        if (!is_eval_key(spec.axes[a].key)) w += spec.axes[a].key + "=" + points[cells[c].point].values[a] + ", ";
      return w;
    }(), cells[c].seed);
  }

  void run_child(std::vector<std::string> args, const std::string& log, const std::string& what) {
    std::vector<std::string> argv = launcher;
    argv.push_back(jwm);
    argv.insert(argv.end(), args.begin(), args.end());
    {
      std::string line = "$";
      for (const auto& a : argv) line += " " + a;
      file_append(log, line + "\n");
    }
    std::string err;
    const int st = subprocess_run(argv, log, [] { return stop_signals_received() != 0; }, &err);
    if (const int sig = stop_signals_received())
      throw StudyStopped{fmt::format("study: stopped by signal {} during {}: re-run the same command to resume", sig, what)};
    JWM_CHECK(st != -1, "study: {}: cannot start '{}': {}", what, argv[0], err);
    JWM_CHECK(WIFEXITED(st) && WEXITSTATUS(st) == 0, "study: {} failed ({} {}): {} (log: {})", what,
              WIFEXITED(st) ? "exit" : "signal", WIFEXITED(st) ? WEXITSTATUS(st) : WTERMSIG(st), last_line(log), log);
  }

  std::string latest(const StudyCell& c) const {
    std::error_code ec;
    const fs::path l = fs::read_symlink(fs::path(dir(c.run_dir)) / "checkpoints" / "latest", ec);
    return ec ? std::string() : l.filename().string();
  }
  bool trained_fully(const StudyCell& c) const { return latest(c) == fmt::format("epoch-{:04d}", c.epochs); }

  void train(std::size_t ci) {
    const StudyCell& c = cells[ci];
    if (trained_fully(c)) {
      std::fprintf(stderr, "study: %s: trained earlier, skipped\n", cell_name(ci).c_str());
      return;
    }
    fs::create_directories(dir("logs"));
    const std::string log = dir(fmt::format("logs/cell-{:04d}.train.log", ci)), rd = dir(c.run_dir);
    const std::string was = latest(c);
    std::vector<std::string> args{"train"};
    if (!was.empty()) {
      args.insert(args.end(), {"--run-dir", rd, "--resume", "--quiet"});
      std::fprintf(stderr, "study: %s: resuming from %s\n", cell_name(ci).c_str(), was.c_str());
    } else {
      args.insert(args.end(), {"--config", spec.base});
      for (const auto& kv : c.train_sets) args.insert(args.end(), {"--set", kv});
      args.insert(args.end(), {"--run-dir", rd, "--quiet"});
      std::fprintf(stderr, "study: %s: training\n", cell_name(ci).c_str());
    }
    run_child(args, log, "training of " + cell_name(ci));
    JWM_CHECK(trained_fully(c), "study: {}: jwm train exited 0 without its final checkpoint epoch-{:04d} (latest: {}): "
              "expected a finished run (log: {})", cell_name(ci), c.epochs, latest(c), log);
    ++trained;
  }

  // Episodes recorded in an evaluation directory of the cell's final checkpoint (0 if they are another's).
  int64_t recorded(std::size_t ci, const std::string& ed) const {
    const fs::path cj = fs::path(ed) / "eval_config.json";
    if (!fs::exists(cj) || !trained_fully(cells[ci])) return 0;
    nlohmann::json j;
    try {
      j = nlohmann::json::parse(file_read_all("evaluation config", cj.string()));
    } catch (const nlohmann::json::exception&) {
      return 0;  // jwm eval will name the file
    }
    const std::string ck = (fs::path(dir(cells[ci].run_dir)) / "checkpoints" / "latest").string();
    if (!j.is_object() || !j.contains("checkpoint") || j["checkpoint"] != checkpoint_content_id(ck)) return 0;
    int64_t n = 0;
    for (const auto& r : eval_read_records(ed)) n += r.episode < spec.episodes;
    return n;
  }

  void evaluate(std::size_t ci, std::size_t p, uint64_t seed, uint64_t es) {
    const std::string ed = eval_dir(p, seed, es);
    const int64_t have = recorded(ci, ed);
    const std::string what = fmt::format("evaluation p{:04d}-s{}-e{} of {}", p, seed, es, cell_name(ci));
    if (have >= spec.episodes) {
      std::fprintf(stderr, "study: %s: evaluated earlier (%lld episodes), skipped\n", what.c_str(), (long long)have);
      return;
    }
    std::fprintf(stderr, "study: %s: %s\n", what.c_str(),
                 have ? fmt::format("resuming, {} of {} episodes were done", have, spec.episodes).c_str() : "evaluating");
    std::vector<std::string> args{"eval", "--checkpoint",
                                  (fs::path(dir(cells[ci].run_dir)) / "checkpoints" / "latest").string(), "--out", ed,
                                  "--config", spec.base};
    for (const auto& kv : points[p].eval_sets) args.insert(args.end(), {"--set", kv});
    args.insert(args.end(), {"--set", "env=" + points[p].env, "--set", fmt::format("episodes={}", spec.episodes), "--set",
                             fmt::format("seed={}", es), "--quiet"});
    fs::create_directories(dir("logs"));
    run_child(args, dir(fmt::format("logs/p{:04d}-s{}-e{}.eval.log", p, seed, es)), what);
    JWM_CHECK(recorded(ci, ed) >= spec.episodes, "study: {}: jwm eval exited 0 with {} of {} episodes recorded in {}",
              what, recorded(ci, ed), spec.episodes, ed);
    ++evaluated;
  }

  void run_cell(std::size_t ci) {
    train(ci);
    for (std::size_t p = 0; p < points.size(); ++p)
      for (uint64_t seed : spec.seeds)
        if (cell_of(p, seed) == ci)
          for (uint64_t es : spec.eval_seeds) evaluate(ci, p, seed, es);
  }

  // Every row, if every evaluation is complete.
  bool rows(std::vector<StudyRow>& out) const {
    out.clear();
    for (std::size_t p = 0; p < points.size(); ++p)
      for (uint64_t seed : spec.seeds)
        for (uint64_t es : spec.eval_seeds) {
          const std::size_t ci = cell_of(p, seed);
          const std::string ed = eval_dir(p, seed, es);
          if (recorded(ci, ed) < spec.episodes) return false;
          std::vector<EpisodeRecord> recs;
          for (auto& r : eval_read_records(ed))
            if (r.episode < spec.episodes) recs.push_back(std::move(r));
          const EvalSummary s = eval_summarize(recs, points[p].env);
          StudyRow r;
          r.point = int64_t(p), r.cell = int64_t(ci), r.values = points[p].values, r.seed = seed, r.eval_seed = es;
          r.episodes = s.episodes, r.success = s.success, r.success_se = s.success_se, r.end_dist = s.end_dist,
          r.end_dist_se = s.end_dist_se;
          out.push_back(std::move(r));
        }
    return true;
  }

  void aggregate(const std::vector<StudyRow>& rs) const {
    const StudyLock lock(o.out);  // two array tasks finishing together write the same files in turn
    const std::string csv = study_csv_write(spec.axes, rs);
    file_write_atomic(dir("study.csv"), csv);
    // the findings are computed from the table as written (the unit test's path: tests/trainer/test_study_aggregate)
    const auto found = study_findings(spec.axes, spec.metrics, study_csv_read(csv, spec.axes, dir("study.csv")));
    const std::string md = study_findings_md(spec.name, spec.metrics, found);
    for (const auto& f : found) {
      std::string name = f.axis.key;
      std::replace(name.begin(), name.end(), '.', '_');
      file_write_atomic(dir(name + ".png"), study_chart_png(f, spec.metrics, 0));
    }
    file_write_atomic(dir("findings.md"), md);
    std::printf("%s", md.c_str());
  }
};

// DIR/study.json: the spec's content identity. A directory made by another spec (another hash), or not made by
// jwm study, is refused before anything is written in it.
void study_claim_dir(const StudySpec& s, std::size_t ncells, const std::string& out) {
  const fs::path j = fs::path(out) / "study.json";
  auto check_empty = [&] {
    if (!fs::exists(out)) return;
    JWM_CHECK(fs::is_directory(out), "--out {}: exists and is not a directory", out);
    for (const auto& e : fs::directory_iterator(out)) {
      const std::string n = e.path().filename().string();
      JWM_CHECK(n == "study.lock" || n == "study.json.partial" || fs::exists(j),
                "--out {}: not empty and has no study.json: expected a new directory or one made by jwm study", out);
    }
  };
  if (!fs::exists(j)) check_empty();  // before the lock file is created in a user's directory
  fs::create_directories(out);
  const StudyLock lock(out);
  if (!fs::exists(j)) {
    check_empty();
    const nlohmann::json rec{{"format", "jwm-study"}, {"spec", s.path}, {"name", s.name}, {"spec_hash", s.hash},
                             {"cells", ncells}};
    file_write_atomic(j.string(), rec.dump(1) + "\n");
    return;
  }
  nlohmann::json old;
  try {
    old = nlohmann::json::parse(file_read_all("study record", j.string()));
  } catch (const nlohmann::json::exception& e) {
    JWM_FAIL("{}: corrupt JSON: {}", j.string(), e.what());
  }
  JWM_CHECK(old.is_object() && old.value("format", "") == "jwm-study" && old.contains("spec_hash"),
            "{}: not a jwm study record: expected format \"jwm-study\" with a spec_hash", j.string());
  JWM_CHECK(old["spec_hash"] == s.hash,
            "--out {}: holds the study of another spec (spec {}, hash {}; this spec {} has hash {}): use a new --out, "
            "or the spec it was made by",
            out, old.value("spec", "?"), old["spec_hash"].dump(), s.path, s.hash);
}

}  // namespace

void study_run(const StudyOptions& o) {
  Runner r{o, {}, {}, {}, {}, {}};
  r.spec = study_spec_load(o.spec, r.points, r.cells);
  if (o.count) {
    std::printf("%zu\n", r.cells.size());
    return;
  }
  JWM_CHECK(!o.out.empty(), "study: --out DIR is required (except with --count)");
  JWM_CHECK(o.cell < int64_t(r.cells.size()), "--cell {}: the study {} has only {} cells (0 to {})", o.cell, o.spec,
            r.cells.size(), r.cells.size() - 1);
  {
    std::istringstream in(o.launcher);
    for (std::string t; in >> t;) {
      for (auto pos = t.find("{ranks}"); pos != std::string::npos; pos = t.find("{ranks}"))
        t.replace(pos, 7, std::to_string(r.spec.ranks));
      r.launcher.push_back(t);
    }
  }
  r.jwm = o.jwm.empty() ? exe_path() : o.jwm;
  file_check_dir_not_input("--out", o.out, {"study.json", "study.csv", "findings.md"},
                           {{"--spec", o.spec}, {"base", r.spec.base}});
  study_claim_dir(r.spec, r.cells.size(), o.out);
  StopSignalsArmed armed;  // SIGTERM/SIGUSR1 are passed to the running child, which checkpoints; then we stop
  try {
    if (o.cell >= 0) {
      r.run_cell(std::size_t(o.cell));
    } else {
      for (std::size_t c = 0; c < r.cells.size(); ++c) r.run_cell(c);
    }
  } catch (const StudyStopped& s) {
    std::fprintf(stderr, "%s\n", s.message.c_str());
    return;
  }
  std::fprintf(stderr, "study: trained %d cell(s), ran %d evaluation(s)\n", r.trained, r.evaluated);
  std::vector<StudyRow> rows;
  if (r.rows(rows)) {
    r.aggregate(rows);
    std::fprintf(stderr, "study: %zu rows -> %s/study.csv, findings.md\n", rows.size(), o.out.c_str());
  } else {
    std::fprintf(stderr, "study: cell %lld done; other cells are unfinished: study.csv is written once every cell is\n",
                 (long long)o.cell);
  }
}

}  // namespace jwm
