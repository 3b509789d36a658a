// eval_ranks.cpp — the two sides of `jwm train --eval-ranks K` and their messages (Note [Evaluation ranks]).
#include "trainer/eval_ranks.h"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <deque>
#include <filesystem>
#include <fstream>
#include <optional>

#include "base/check.h"
#include "base/file_atomic.h"
#include "base/stop_signals.h"
#include "eval/envs/registry.h"
#include "eval/plan/checkpoint_eval.h"
#include "trainer/train_checkpoint.h"

namespace fs = std::filesystem;

namespace jwm {

namespace {

// world communicator: training rank 0 → evaluation leader, and back; evaluation communicator: leader → the others
constexpr int kTagAnnounce = 0x4a57;  // int64 {kind, epoch}
constexpr int kTagStatus = 0x4a58;    // "0" ok, or "1" + the evaluation side's error
constexpr int kTagWork = 0x4a59;      // int64 epoch to evaluate, −1: stop
enum : int64_t { kCheckpoint = 1, kEndOk = 2, kEndStopped = 3, kRunDirReady = 4 };

std::string epoch_name(int64_t epoch) { return fmt::format("epoch-{:04d}", epoch); }

int64_t read_i64(const std::string& m, std::size_t i, const char* what) {
  JWM_CHECK(m.size() >= (i + 1) * sizeof(int64_t), "{}: message of {} bytes, expected at least {}", what, m.size(),
            (i + 1) * sizeof(int64_t));
  int64_t v = 0;
  std::memcpy(&v, m.data() + i * sizeof(int64_t), sizeof v);
  return v;
}

// ---- training side -------------------------------------------------------------------------------------------

struct Announcement {
  int64_t msg[2];
  Comm::Request req;
};

std::string train_side(const Comm& world, const Comm& train, int leader, const RunConfig& rc, const TrainOptions& opt,
                       TrainSummary& sum) {
  std::deque<Announcement> sent;  // buffers stay put until their sends complete (deque growth keeps elements)
  auto announce = [&](int64_t kind, int64_t epoch) {
    Announcement& a = sent.emplace_back();
    a.msg[0] = kind, a.msg[1] = epoch;
    a.req = world.isend(a.msg, sizeof a.msg, leader, kTagAnnounce);
    while (!sent.empty() && world.test(sent.front().req)) sent.pop_front();
  };
  bool status_in = false;
  std::string status;
  auto take_status = [&](std::string m) {
    status = std::move(m), status_in = true;
    JWM_CHECK(!status.empty() && (status[0] == '0' || status[0] == '1'), "evaluation status message malformed");
  };
  TrainOptions o = opt;
  o.on_run_dir_ready = [&] {
    if (opt.on_run_dir_ready) opt.on_run_dir_ready();
    if (train.is_root()) announce(kRunDirReady, 0);
  };
  o.on_epoch_end = [&](const std::string& dir, int64_t epochs) {
    if (opt.on_epoch_end) opt.on_epoch_end(dir, epochs);
    if (train.is_root()) announce(kCheckpoint, epochs);
  };
  o.poll_stop = [&]() -> std::string {
    std::string r = opt.poll_stop ? opt.poll_stop() : std::string();
    if (train.is_root() && !status_in && world.iprobe(leader, kTagStatus)) take_status(world.recv(leader, kTagStatus));
    if (status_in && status[0] == '1' && r.empty()) r = "the evaluation ranks failed";
    return r;
  };
  std::string err = error_capture([&] { sum = train_run(train, rc, o); });
  if (train.is_root()) {
    const std::string e2 = error_capture([&] {
      announce(err.empty() && !sum.preempted ? kEndOk : kEndStopped, -1);
      if (!status_in) take_status(comm_recv_idle(world, leader, kTagStatus));
      for (auto& a : sent) world.wait(a.req);
    });
    if (err.empty()) err = e2;
  }
  return err;
}

// ---- evaluation side -----------------------------------------------------------------------------------------

struct EvalSide {
  const Comm& world;
  Comm& ev;
  int train_root = 0;
  const TrainOptions& opt;
  const EvalRanksOptions& e;
  fs::path run, table;

  // Evaluates one epoch on every evaluation rank; "" or the error (the same on all of them: eval_checkpoint agrees).
  std::string evaluate(int64_t epoch) {
    const std::string ck = (run / "checkpoints" / epoch_name(epoch)).string(),
                      out = (run / "eval" / epoch_name(epoch)).string();
    EvalSummary s;
    const auto t0 = std::chrono::steady_clock::now();
    const std::string err = error_capture([&] { s = eval_checkpoint(ev, ck, e.eval, out, table.string(), e.encoder_weights); });
    if (!err.empty()) return fmt::format("evaluation of {}: {}", ck, err);
    if (ev.is_root() && opt.progress) {
      std::printf("eval epoch %lld: success %.3f ± %.3f over %lld episodes, end distance %.4g ± %.3g (%.1f s) -> %s\n",
                  (long long)epoch, s.success, s.success_se, (long long)s.episodes, s.end_dist, s.end_dist_se,
                  std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(), table.c_str());
      std::fflush(stdout);
    }
    return "";
  }

  std::string run_leader() {
    std::string err;
    bool status_sent = false;
    Comm::Request status_req;
    std::string status_msg;
    auto send_status = [&] {
      if (status_sent) return;
      status_msg = err.empty() ? "0" : "1" + err;
      status_req = world.isend(status_msg.data(), status_msg.size(), train_root, kTagStatus);
      status_sent = true;
    };
    // The run directory is training rank 0's to claim (Note [Run directory ownership], trainer/run_dir.h): nothing
    // is written into it, or read from it, before it announces that it holds it. An end first: training failed
    // at its start (a refused run directory), and the evaluation side has nothing to do.
    bool ended = false, stopped = false, ready = false;
    std::optional<int64_t> pending;
    int64_t skip_from = -1, skip_to = -1;
    auto take = [&](const std::string& m) {
      const int64_t kind = read_i64(m, 0, "announcement"), epoch = read_i64(m, 1, "announcement");
      if (kind == kRunDirReady) {
        ready = true;
      } else if (kind == kCheckpoint) {
        if (pending) {
          if (skip_from < 0) skip_from = *pending;
          skip_to = *pending;
        }
        pending = epoch;
      } else {
        ended = true, stopped = kind == kEndStopped;
      }
    };
    while (!ready && !ended) take(comm_recv_idle(world, train_root, kTagAnnounce));
    if (ready) err = error_capture([&] {
      fs::create_directories(run / "eval");
      nlohmann::json j = eval_config_to_json(e.eval);
      j["memory_mb"] = e.eval.memory_mb, j["video_dir"] = e.eval.video_dir;
      file_write_atomic((run / "eval" / "config.json").string(), j.dump(1) + "\n");
    });
    if (!err.empty()) send_status();  // training stops at its next step
    // a resumed run: the checkpoint it resumes from may not have been evaluated yet (the job ended first)
    if (ready && err.empty() && opt.resume) {
      const std::string latest = train_checkpoint_latest(run.string());
      std::error_code ec;
      const std::string name = latest.empty() ? "" : fs::read_symlink(latest, ec).filename().string();
      if (name.rfind("epoch-", 0) == 0) {
        const int64_t ep = std::atoll(name.c_str() + 6);
        if (ep > 0 && !eval_table_has(table.string(), ep)) pending = ep;
      }
    }
    auto tell = [&](int64_t epoch) {
      for (int r = 1; r < ev.size(); ++r) ev.send(&epoch, sizeof epoch, r, kTagWork);
    };
    for (;;) {
      const bool can_eval = err.empty() && !stopped && stop_signals_received() == 0;
      if (!ended && !(pending && can_eval)) take(comm_recv_idle(world, train_root, kTagAnnounce));
      while (!ended && world.iprobe(train_root, kTagAnnounce)) take(world.recv(train_root, kTagAnnounce));
      if (pending && err.empty() && !stopped && stop_signals_received() == 0) {
        if (skip_from >= 0 && opt.progress) {
          std::printf("eval: fell behind training: skipped epochs %lld..%lld, evaluating epoch %lld\n",
                      (long long)skip_from, (long long)skip_to, (long long)*pending);
          std::fflush(stdout);
        }
        skip_from = skip_to = -1;
        const int64_t ep = *pending;
        pending.reset();
        tell(ep);
        err = evaluate(ep);
        if (!err.empty()) send_status();  // training stops at its next step
        continue;
      }
      if (ended) break;
    }
    if (pending && opt.progress && err.empty())
      std::printf("eval: training stopped; epoch %lld not evaluated (a --resume evaluates it)\n", (long long)*pending);
    tell(-1);
    send_status();
    world.wait(status_req);
    return err;
  }

  std::string run_follower() {
    std::string err;
    for (;;) {
      const int64_t ep = read_i64(comm_recv_idle(ev, 0, kTagWork), 0, "evaluation work");
      if (ep < 0) break;
      const std::string e2 = evaluate(ep);
      if (err.empty()) err = e2;
    }
    return err;
  }
};

}  // namespace

void eval_ranks_check(int k, int world_size) {
  JWM_CHECK(k >= 0 && k < world_size,
            "--eval-ranks {}: expected 0..{} (fewer than the job's {} rank(s): at least one rank must train)", k,
            world_size - 1, world_size);
}

EvalConfig eval_ranks_config(const YAML::Node& section, const std::string& cache_env, const RunConfig& rc,
                             const std::string& where) {
  YAML::Node n = section && !section.IsNull() ? YAML::Clone(section) : YAML::Node(YAML::NodeType::Map);
  JWM_CHECK(n.IsMap(), "{}: eval: expected a mapping of eval keys", where);
  if (!n["env"]) {
    // the registry's row for the cache's simulator names the task evaluated on its data (tabletop → tabletop-reach)
    const auto envs = env_names();
    JWM_CHECK(std::find(envs.begin(), envs.end(), cache_env) != envs.end(),
              "{}: eval.env not given and the cache's environment '{}' is not an evaluation task (expected one of {})",
              where, cache_env, fmt::join(eval_env_names(), ", "));
    n["env"] = eval_task_of_env(cache_env);
  }
  if (!n["episodes"]) n["episodes"] = 8;
  const EvalConfig c = eval_config_from_yaml(n, where + ": eval");
  const int64_t w = rc.data.train.frames - 1;
  JWM_CHECK(c.window <= w, "{}: eval.window = {}: expected 1..{} (the training slices have data.frames = {} frames)",
            where, c.window, w, rc.data.train.frames);
  return c;
}

TrainSummary train_with_eval_ranks(const Comm& world, const RunConfig& rc, const TrainOptions& opt,
                                   const EvalRanksOptions& e) {
  eval_ranks_check(e.ranks, world.size());
  if (e.ranks == 0) return train_run(world, rc, opt);
  const int n_train = world.size() - e.ranks;
  const bool is_eval = world.rank() >= n_train;
  Comm mine = world.split(is_eval ? 1 : 0, world.rank());
  TrainSummary sum;
  std::string err;
  if (!is_eval) {
    err = train_side(world, mine, n_train, rc, opt, sum);
  } else {
    StopSignalsArmed signals;  // not killed by a preemption signal; no new epoch after one
    EvalSide side{world, mine, 0, opt, e, fs::path(opt.run_dir), fs::path(opt.run_dir) / "eval" / "epochs.csv"};
    err = mine.is_root() ? side.run_leader() : side.run_follower();
  }
  Comm::Request done = world.ibarrier();
  comm_wait_idle(world, done);
  world.error_agree(err);
  return sum;
}

}  // namespace jwm
