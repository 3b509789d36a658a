// datagen.cpp — `jwm gen-data`: random-policy / scripted-expert trajectory datasets (data/trajectory.h).
//
// Note [Rank-count-independent datasets]: episode i is generated from datagen_episode_seed(seed, i) only,
// by rank i % W. Rank 0 owns the writer and writes episodes strictly in index order: its own episodes it
// generates in place, the others it receives (MPI point-to-point, one message per episode) from their
// rank. The file therefore holds the same episodes for any rank count W, and rank 0 never holds more than
// one episode in memory. Workers that fail send an error record instead of an episode so rank 0 can
// report it rather than wait forever; rank 0 drains every worker to its end record before the ranks agree
// on the outcome (comm.h, Note [Error agreement]), so a failure anywhere is one error on every rank.
#include "eval/datagen/datagen.h"

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <deque>
#include <filesystem>
#include <thread>

#include <fmt/ranges.h>

#include "base/file_atomic.h"
#include "base/check.h"
#include "base/progress.h"
#include "base/rng.h"
#include "data/trajectory.h"
#include "eval/envs/env.h"
#include "eval/envs/policy.h"

namespace jwm {

namespace {

// Rolls one episode: frame/state/proprio at every step t, then the policy's action moves state t → t+1.
// The last action row is zero padding (trajectory.h).
Episode datagen_episode(Env& env, DataPolicy& policy, uint64_t episode_seed, int render_size) {
  const EnvSpec& sp = env.spec();
  env.reset(episode_seed & 0xffffffffull);
  policy.begin_episode(env, episode_seed);
  const int64_t T = policy.episode_steps();
  JWM_CHECK(T > 0, "gen-data: {} policy asked for an episode of {} steps", sp.name, T);
  const size_t A = sp.action_dim, Q = sp.proprio_dim, S = sp.state_dim;
  const size_t frame = static_cast<size_t>(render_size) * render_size * 3;
  Episode ep;
  ep.T = T;
  ep.frames.resize(T * frame);  // (T, R, R, 3)
  ep.actions.assign(T * A, 0.f);  // (T, A)
  ep.proprio.resize(T * Q);     // (T, Q)
  ep.state.resize(T * S);       // (T, S)
  for (int64_t t = 0; t < T; ++t) {
    env.render(ep.frames.data() + t * frame, render_size, render_size);
    const auto s = env.state(), q = env.proprio();
    JWM_CHECK(s.size() == S && q.size() == Q, "gen-data: {} returned a state/proprio of the wrong size", sp.name);
    for (size_t k = 0; k < S; ++k) ep.state[t * S + k] = static_cast<float>(s[k]);
    for (size_t k = 0; k < Q; ++k) ep.proprio[t * Q + k] = static_cast<float>(q[k]);
    if (t + 1 < T) {
      const auto a = policy.act(env);
      JWM_CHECK(a.size() == A, "gen-data: {} policy returned {} action values, expected {}", sp.name, a.size(), A);
      for (size_t k = 0; k < A; ++k) ep.actions[t * A + k] = static_cast<float>(a[k]);
      env.step(a);
    }
  }
  return ep;
}

// Messages from a worker to rank 0 (tag kEpisodeTag), in its episode order: int64 header {status, T}, then
// for an episode (status 0) frames, actions, proprio, state; for an error (1) the error text; the end
// record (2) comes last. Rank 0 sends each worker one stop message (tag kStopTag): at the end, or early
// when it failed so the worker stops generating.
constexpr int kEpisodeTag = 4242, kStopTag = 4243;
constexpr int64_t kRecordEpisode = 0, kRecordError = 1, kRecordEnd = 2;

std::string episode_pack(const Episode& ep) {
  const int64_t hdr[2] = {kRecordEpisode, ep.T};
  std::string b(sizeof(hdr), '\0');
  std::memcpy(b.data(), hdr, sizeof(hdr));
  b.append(reinterpret_cast<const char*>(ep.frames.data()), ep.frames.size());
  for (const auto* v : {&ep.actions, &ep.proprio, &ep.state})
    b.append(reinterpret_cast<const char*>(v->data()), v->size() * sizeof(float));
  return b;
}

std::string record_pack(int64_t status, const std::string& text) {
  const int64_t hdr[2] = {status, 0};
  std::string b(sizeof(hdr), '\0');
  std::memcpy(b.data(), hdr, sizeof(hdr));
  return b + text;
}

int64_t record_status(const std::string& b) {
  int64_t status = -1;
  JWM_CHECK(b.size() >= 2 * sizeof(int64_t), "gen-data: truncated message of {} bytes", b.size());
  std::memcpy(&status, b.data(), sizeof status);
  return status;
}

Episode episode_unpack(const std::string& b, const TrajectoryInfo& in, int64_t index) {
  int64_t hdr[2];
  JWM_CHECK(b.size() >= sizeof(hdr), "gen-data: truncated message for episode {}", index);
  std::memcpy(hdr, b.data(), sizeof(hdr));
  if (hdr[0] == kRecordError) JWM_FAIL("gen-data: episode {} failed on its rank: {}", index, b.substr(sizeof(hdr)));
  JWM_CHECK(hdr[0] == kRecordEpisode, "gen-data: episode {}: its rank ended before sending it (record {})", index, hdr[0]);
  Episode ep;
  ep.T = hdr[1];
  const size_t T = ep.T, frame = static_cast<size_t>(in.height) * in.width * 3;
  const size_t want = sizeof(hdr) + T * frame + T * (in.action_dim + in.proprio_dim + in.state_dim) * sizeof(float);
  JWM_CHECK(b.size() == want, "gen-data: episode {} message has {} bytes, expected {}", index, b.size(), want);
  const char* p = b.data() + sizeof(hdr);
  ep.frames.assign(reinterpret_cast<const uint8_t*>(p), reinterpret_cast<const uint8_t*>(p) + T * frame);
  p += T * frame;
  for (auto [v, n] : {std::pair{&ep.actions, in.action_dim}, {&ep.proprio, in.proprio_dim}, {&ep.state, in.state_dim}}) {
    v->resize(T * n);
    std::memcpy(v->data(), p, T * n * sizeof(float));
    p += T * n * sizeof(float);
  }
  return ep;
}

uint64_t datagen_episode_seed(uint64_t seed, int64_t episode) { return rng_seed_mix(seed, static_cast<uint64_t>(episode)); }

// Waiting ranks sleep between polls instead of spinning inside MPI: on a machine with as many cores as
// ranks, a spinning rank 0 would take CPU from the workers it waits for.
void mpi_idle() { std::this_thread::sleep_for(std::chrono::microseconds(200)); }

}  // namespace

namespace {

void datagen_check_options(const DatagenOptions& o) {
  JWM_CHECK(o.format == "h5", "gen-data: --format '{}': expected h5 or droid", o.format);
  JWM_CHECK(!o.out.empty(), "gen-data: --out is required");
  JWM_CHECK(!std::filesystem::is_directory(o.out), "gen-data: --out {}: is a directory: expected a file path", o.out);
  JWM_CHECK(o.episodes == -1 || o.episodes > 0, "gen-data: --episodes {}: expected a positive count", o.episodes);
  JWM_CHECK(o.steps == -1 || o.steps >= 2, "gen-data: --steps {}: expected at least 2 frames per episode", o.steps);
}

// Mesa's llvmpipe (OSMesa) renders with one thread per core in every process; with several ranks per
// machine that oversubscribes the cores. Unless the user chose, give each rank its share (read by Mesa
// when the first GL context of the process is created, which happens after this point).
void datagen_share_render_threads(const Comm& comm) {
  if (comm.size() > 1 && std::getenv("LP_NUM_THREADS") == nullptr) {
    const unsigned hw = std::max(1u, std::thread::hardware_concurrency());
    const std::string n = std::to_string(std::max(1u, hw / static_cast<unsigned>(comm.size())));
    setenv("LP_NUM_THREADS", n.c_str(), 0);
  }
}

TrajectoryInfo datagen_info(const DatagenOptions& o, const EnvSpec& sp, int64_t N, int R) {
  TrajectoryInfo info;
  info.env = sp.name;
  info.control_hz = sp.control_hz;
  info.n_episodes = N;
  info.action_dim = sp.action_dim;
  info.proprio_dim = sp.proprio_dim;
  info.state_dim = sp.state_dim;
  info.height = info.width = R;
  // No rank count or time in here: the file must not depend on how it was generated in parallel.
  info.provenance = fmt::format("jwm gen-data --env {} --episodes {} --steps {} --seed {} --render-size {} --noise {}",
                                o.env, N, o.steps, o.seed, R, o.noise);
  return info;
}

// Rank 0 opens the output before any episode is exchanged and everyone learns whether that worked, so a
// bad --out is one clean error on every rank.
std::unique_ptr<TrajectoryWriter> datagen_open_writer(const Comm& comm, const DatagenOptions& o,
                                                      const TrajectoryInfo& info) {
  std::unique_ptr<TrajectoryWriter> writer;
  try {
    comm_run_agreed(comm, [&] {
      if (comm.rank() == 0) writer = std::make_unique<TrajectoryWriter>(o.out, info);
    });
  } catch (const Error&) {
    std::error_code ec;
    if (comm.rank() == 0) std::filesystem::remove(file_partial_path(o.out), ec);
    throw;
  }
  return writer;
}

// A worker: generates its episodes (i = rank, rank + W, ...) and sends them to rank 0; returns its error, if any.
std::string datagen_worker_send(Comm& comm, const DatagenOptions& o, Env& env, DataPolicy& policy, int64_t N, int R) {
  const int W = comm.size(), me = comm.rank();
  std::string err;
  // Non-blocking sends with a bounded window: the worker keeps generating while rank 0 is busy with its
  // own episodes or the disk, instead of stepping in lockstep with it (a blocking send of a large
  // message waits for the matching receive).
  constexpr size_t kWindow = 8;
  std::deque<std::pair<std::string, Comm::Request>> inflight;
  auto wait_oldest = [&] {
    while (!comm.test(inflight.front().second)) mpi_idle();
    inflight.pop_front();
  };
  auto send = [&](std::string msg) {
    if (inflight.size() >= kWindow) wait_oldest();
    inflight.emplace_back(std::move(msg), Comm::Request{});
    auto& [buf, req] = inflight.back();
    req = comm.isend(buf.data(), buf.size(), 0, kEpisodeTag);
  };
  bool stopped = false;
  for (int64_t i = me; i < N; i += W) {
    if (comm.iprobe(0, kStopTag)) {  // rank 0 failed: generating more would be wasted
      comm.recv(0, kStopTag);
      stopped = true;
      break;
    }
    err = error_capture([&] { send(episode_pack(datagen_episode(env, policy, datagen_episode_seed(o.seed, i), R))); });
    if (!err.empty()) {
      send(record_pack(kRecordError, err));  // rank 0 reports it at episode i
      break;
    }
  }
  send(record_pack(kRecordEnd, ""));
  while (!inflight.empty()) wait_oldest();
  // Rank 0 sends every worker exactly one stop message, at its end or at its failure.
  if (!stopped) {
    while (!comm.iprobe(0, kStopTag)) mpi_idle();
    comm.recv(0, kStopTag);
  }
  return err;
}

// Rank 0: writes every episode in order (its own, and the workers' as they arrive), then stops the workers;
// returns its error, if any (the unfinished file is removed).
std::string datagen_root_write(Comm& comm, const DatagenOptions& o, Env& env, DataPolicy& policy,
                               std::unique_ptr<TrajectoryWriter>& writer, const TrajectoryInfo& info, int64_t N, int R) {
  const int W = comm.size();
  std::string err = error_capture([&] {
    ProgressBar bar(o.progress, "gen-data", N, "episodes", "ep/s");
    for (int64_t i = 0; i < N; ++i) {
      const int src = static_cast<int>(i % W);
      if (src == 0) {
        writer->write_episode(i, datagen_episode(env, policy, datagen_episode_seed(o.seed, i), R));
      } else {
        while (!comm.iprobe(src, kEpisodeTag)) mpi_idle();
        writer->write_episode(i, episode_unpack(comm.recv(src, kEpisodeTag), info, i));
      }
      bar.set(i + 1);
    }
    writer->finalize();
  });
  if (!err.empty()) {
    writer.reset();  // closes the unfinished file before it is removed
    std::error_code ec;
    std::filesystem::remove(file_partial_path(o.out), ec);
  }
  // Stop every worker, then take what each still sends up to its end record, so no send is left pending.
  // Non-blocking stops: a worker blocked on a full send window only reads its stop once we drain it.
  const int64_t stop = 1;
  std::vector<Comm::Request> stops;
  for (int r = 1; r < W; ++r) stops.push_back(comm.isend(&stop, sizeof stop, r, kStopTag));
  for (int r = 1; r < W; ++r)
    while (true) {
      while (!comm.iprobe(r, kEpisodeTag)) mpi_idle();
      if (record_status(comm.recv(r, kEpisodeTag)) == kRecordEnd) break;
    }
  for (auto& s : stops) comm.wait(s);
  return err;
}

}  // namespace

void datagen_run(Comm& comm, const DatagenOptions& o) {
  bool known = false;
  for (const auto& n : env_names()) known |= n == o.env;
  JWM_CHECK(known, "gen-data: --env '{}': expected one of {}", o.env, fmt::join(env_names(), ", "));
  if (o.format == "droid") {
    datagen_droid_run(comm, o);
    return;
  }
  datagen_check_options(o);
  datagen_share_render_threads(comm);
  // Every rank builds its env and policy first, so a configuration error is raised identically on all
  // ranks before any message is exchanged.
  auto env = env_make(o.env);
  auto policy = data_policy_make(o.env, DataPolicyOptions{o.steps, o.noise});
  const EnvSpec sp = env->spec();
  JWM_CHECK(o.render_size == -1 || o.render_size > 0, "gen-data: --render-size {}: expected a positive size (or -1: native)",
            o.render_size);
  const int R = o.render_size > 0 ? o.render_size : sp.render_size;
  JWM_CHECK(R > 0 && R <= 2048, "gen-data: --render-size {}: expected 1..2048", R);
  const int64_t N = o.episodes > 0 ? o.episodes : data_policy_reference_episodes(o.env);
  const TrajectoryInfo info = datagen_info(o, sp, N, R);
  std::unique_ptr<TrajectoryWriter> writer = datagen_open_writer(comm, o, info);
  const std::string err = comm.rank() != 0 ? datagen_worker_send(comm, o, *env, *policy, N, R)
                                           : datagen_root_write(comm, o, *env, *policy, writer, info, N, R);
  comm.error_agree(err);
}

}  // namespace jwm
