// evaluate.cpp — distributed, resumable evaluation (Note [Rank-count-independent evaluation]).
#include "eval/plan/evaluate.h"

#include <fmt/format.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <set>

#include "data/trajectory.h"
#include "eval/envs/registry.h"
#include "base/check.h"
#include "base/file_atomic.h"
#include "base/file_identity.h"

namespace jwm {
namespace fs = std::filesystem;

namespace {

// Complete lines of a records file; a torn last line (no '\n', the writer was killed) is ignored.
std::vector<std::string> read_complete_lines(const fs::path& p, int64_t* complete_bytes) {
  const std::string s = file_read_all("evaluation records", p.string());
  std::vector<std::string> lines;
  std::size_t b = 0;
  for (std::size_t e; (e = s.find('\n', b)) != std::string::npos; b = e + 1)
    if (e > b) lines.push_back(s.substr(b, e - b));
  if (complete_bytes) *complete_bytes = int64_t(b);
  return lines;
}

}  // namespace

std::vector<EpisodeRecord> eval_read_records(const std::string& dir) {
  std::map<int64_t, EpisodeRecord> by_ep;
  if (!fs::is_directory(dir)) return {};
  std::vector<fs::path> files;
  for (const auto& e : fs::directory_iterator(dir)) {
    const std::string n = e.path().filename().string();
    if (n.rfind("episodes.r", 0) == 0 && e.path().extension() == ".jsonl") files.push_back(e.path());
  }
  std::sort(files.begin(), files.end());
  for (const auto& f : files) {
    // the checked open (Note [Checked open]): a FIFO in place of a records file is an error, not a hang
    const std::string text = file_read_all("episode records", f.string());
    for (EpisodeRecord& r : episode_records_parse(text, f.string())) by_ep.emplace(r.episode, std::move(r));
  }
  std::vector<EpisodeRecord> out;
  for (auto& [k, r] : by_ep) out.push_back(std::move(r));
  return out;
}

EvalSummary eval_summarize(const std::vector<EpisodeRecord>& recs, const std::string& env) {
  EvalSummary s;
  s.episodes = int64_t(recs.size());
  if (recs.empty()) return s;
  const double n = double(recs.size()), thr = task_info(env).success_dist;
  double ss = 0, sd = 0, sd2 = 0;
  for (const auto& r : recs) {
    ss += r.success ? 1 : 0;
    sd += r.final_dist, sd2 += r.final_dist * r.final_dist;
    s.succ_dist += r.final_dist < thr ? 1 : 0;
    s.plan_seconds += r.plan_seconds, s.episode_seconds += r.episode_seconds;
  }
  s.success = ss / n, s.end_dist = sd / n, s.succ_dist /= n, s.plan_seconds /= n, s.episode_seconds /= n;
  // standard error of the mean with the unbiased sample std (0 for a single episode)
  if (recs.size() > 1) {
    s.success_se = std::sqrt(std::max(0.0, (ss - n * s.success * s.success) / (n - 1)) / n);
    s.end_dist_se = std::sqrt(std::max(0.0, (sd2 - n * s.end_dist * s.end_dist) / (n - 1)) / n);
  }
  return s;
}

std::string eval_summary_csv_header() {
  return "episodes,episode_success,episode_success_se,episode_reward,ep_end_dist,ep_end_dist_se,ep_succ_dist,"
         "ep_time,ep_plan_time";
}

std::string eval_summary_csv_row(const EvalSummary& s) {
  // episode_reward: the simulated tasks have no reward signal in this protocol; the reference logs 0 for them
  return fmt::format("{},{:.6f},{:.6f},0,{:.6f},{:.6f},{:.6f},{:.3f},{:.3f}", s.episodes, s.success, s.success_se,
                     s.end_dist, s.end_dist_se, s.succ_dist, s.episode_seconds, s.plan_seconds);
}

namespace {

// What the records in an output directory belong to: the config's keys that change results, the model and the
// checkpoint (video_dir does not change a record).
nlohmann::json eval_identity(const EvalConfig& c, const EvalRunOptions& o) {
  nlohmann::json ident = eval_config_to_json(c);
  ident["model"] = o.model;
  ident["checkpoint"] = o.checkpoint;
  ident.erase("video_dir");
  return ident;
}

// Rank 0: claims dir for the evaluation `ident` — writes its eval_config.json, or refuses one of another evaluation
// naming the first key that differs, or records without one — and returns the episodes not yet recorded.
std::vector<int64_t> eval_dir_claim(const fs::path& dir, const nlohmann::json& ident, const EvalConfig& c) {
  fs::create_directories(dir);
  const fs::path cj = dir / "eval_config.json";
  if (fs::exists(cj)) {
    nlohmann::json old;
    try {
      old = nlohmann::json::parse(file_read_all("evaluation config", cj.string()));
    } catch (const nlohmann::json::exception& e) {
      JWM_FAIL("{}: unreadable: {}", cj.string(), e.what());
    }
    if (old != ident) {
      std::string key = "?", was = "absent", now = "absent";  // the first key that differs, for the one line
      nlohmann::json both = ident;
      if (old.is_object()) both.update(old);
      for (auto it = both.begin(); it != both.end(); ++it)
        if (!old.is_object() || !old.contains(it.key()) || !ident.contains(it.key()) || old[it.key()] != ident[it.key()]) {
          key = it.key();
          if (old.is_object() && old.contains(key)) was = old[key].dump();
          if (ident.contains(key)) now = ident[key].dump();
          break;
        }
      JWM_FAIL("{}: this directory holds results of another evaluation: {} was {}, now {}: use a new --out, or "
               "delete it to start over", cj.string(), key, was, now);
    }
  } else {
    // records without their eval_config.json cannot be told apart from another checkpoint's
    JWM_CHECK(eval_read_records(dir.string()).empty(), "{}: holds episode records but no eval_config.json, so they "
              "cannot be matched to a checkpoint and config: use a new --out", dir.string());
    file_write_atomic(cj.string(), ident.dump(1) + "\n");
  }
  std::set<int64_t> done;
  for (const auto& r : eval_read_records(dir.string())) done.insert(r.episode);
  std::vector<int64_t> todo;
  for (int64_t e = 0; e < c.episodes; ++e)
    if (!done.count(e)) todo.push_back(e);
  return todo;
}

// This rank's share of todo: it pulls the next episode from counter until none is left (or o.stop_after) and
// appends each record to `mine` at once. Returns the error message ("" if none); on an error the counter is pushed
// past the end, so the other ranks stop after their current episode.
std::string eval_episodes_pull(const SharedCounter& counter, int rank, const EvalConfig& c, WorldModel& wm,
                               Env& env, const NormStats& stats, const TrajectoryReader* goals,
                               const std::vector<int64_t>& todo, const fs::path& mine, const EvalRunOptions& o) {
  int64_t ran = 0;
  std::FILE* f = nullptr;
  const std::string err = error_capture([&] {
    for (;;) {
      if (o.stop_after > 0 && ran >= o.stop_after) break;
      const int64_t next = counter.fetch_add(1);
      if (next >= int64_t(todo.size())) break;
      const int64_t ep = todo[std::size_t(next)];
      const EpisodeRecord r = episode_run(c, wm, env, stats, ep, goals);
      const std::string line = episode_record_to_json(r).dump() + "\n";
      if (!f) {  // opened at the first record: a rank with nothing to do leaves no file behind
        f = std::fopen(mine.c_str(), "ab");
        JWM_CHECK(f, "{}: cannot open for appending", mine.string());
      }
      // one write + flush per record: a kill leaves at most one torn line, which the next run drops
      JWM_CHECK(std::fwrite(line.data(), 1, line.size(), f) == line.size() && std::fflush(f) == 0,
                "{}: write failed", mine.string());
      ++ran;
      if (o.progress)
        std::fprintf(stderr, "eval [rank %d] episode %lld: %s, end distance %.3f, plan %.1f s\n", rank,
                     (long long)ep, r.success ? "success" : "failure", r.final_dist, r.plan_seconds);
    }
  });
  if (!err.empty()) counter.fetch_add(int64_t(1) << 40);
  if (f) std::fclose(f);
  return err;
}

// Rank 0: the per-episode table (episodes.csv, sorted) and the summary (eval.csv, the reference's columns).
void eval_tables_write(const fs::path& dir, const std::vector<EpisodeRecord>& recs, const EvalSummary& s) {
  std::string t = "episode,seed,success,final_dist,plan_seconds,episode_seconds,replans,final_cost\n";
  for (const auto& r : recs)
    t += fmt::format("{},{},{},{:.6f},{:.3f},{:.3f},{},{:.6g}\n", r.episode, r.seed, r.success ? 1 : 0, r.final_dist,
                     r.plan_seconds, r.episode_seconds, r.costs.size(),
                     r.costs.empty() || r.costs.back().empty() ? NAN : r.costs.back().back());
  file_write_atomic((dir / "episodes.csv").string(), t);
  file_write_atomic((dir / "eval.csv").string(), eval_summary_csv_header() + "\n" + eval_summary_csv_row(s) + "\n");
}

}  // namespace

// Note [Error agreement]: every phase a rank may fail in alone ends in error_agree (comm_run_agreed; it doubles as
// the barrier), so a failure on any rank ends the evaluation on all of them with the same message, not a hang.
EvalSummary eval_run(Comm& comm, const EvalConfig& c, WorldModel& wm, const NormStats& stats, const EvalRunOptions& o) {
  eval_config_check(c, "eval");
  JWM_CHECK(!o.out_dir.empty(), "eval: no output directory");
  const fs::path dir(o.out_dir);
  // every rank agrees on the config and the finished set before anyone appends: rank 0 reads the finished set and
  // every rank gets its copy (one view of a possibly shared filesystem)
  const nlohmann::json ident = eval_identity(c, o);
  {  // Note [Launch agreement] (comm/comm.h): ranks given other keys, models or budgets would share one directory
    std::vector<std::pair<std::string, std::string>> kv;
    for (auto it = ident.begin(); it != ident.end(); ++it) kv.emplace_back(it.key(), it->dump());
    kv.emplace_back("--stop-after", std::to_string(o.stop_after));
    comm_agree_options(comm, "eval", kv);
  }
  std::vector<int64_t> todo;
  comm_run_agreed(comm, [&] {
    if (comm.is_root()) todo = eval_dir_claim(dir, ident, c);
  });
  int64_t ntodo = int64_t(todo.size());
  comm.bcast(&ntodo, sizeof ntodo);
  todo.resize(std::size_t(ntodo));
  if (ntodo) comm.bcast(todo.data(), sizeof(int64_t) * std::size_t(ntodo));

  const fs::path mine = dir / fmt::format("episodes.r{:04d}.jsonl", comm.rank());
  std::unique_ptr<TrajectoryReader> goals;
  std::unique_ptr<Env> env;
  comm_run_agreed(comm, [&] {
    if (fs::exists(mine)) {  // drop a torn last line before appending
      int64_t good = 0;
      read_complete_lines(mine, &good);
      fs::resize_file(mine, uintmax_t(good));
    }
    if (c.goal_source == GoalSource::dset) goals = std::make_unique<TrajectoryReader>(c.goal_dataset);
    env = eval_env_make(c.env);
  });
  {
    // collective; every rank leaves this block together (normally, or by the agreed error), so its collective
    // free in the destructor is reached by all
    const SharedCounter counter(comm);
    comm.error_agree(eval_episodes_pull(counter, comm.rank(), c, wm, *env, stats, goals.get(), todo, mine, o));
  }

  EvalSummary s;
  comm_run_agreed(comm, [&] {
    std::vector<EpisodeRecord> recs = eval_read_records(o.out_dir);
    std::erase_if(recs, [&](const EpisodeRecord& r) { return r.episode >= c.episodes; });
    s = eval_summarize(recs, c.env);
    if (comm.is_root()) eval_tables_write(dir, recs, s);
  });
  return s;
}

}  // namespace jwm
