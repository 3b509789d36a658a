// run_dir.h — a run directory belongs to one run: jwm creates and marks it (run.json) and locks it while it trains.
// defines: RunIdentity, RunDirLock, run_cache_identity, run_dir_claim
//
// Note [Run directory ownership]: `jwm train --run-dir D` writes config.json, norm_stats.json, the logs and the
// checkpoints of one run into D, and `--resume` trusts all of them. So D must never be shared:
//   * marked: a directory jwm made holds run.json {format "jwm-run", config_hash, cache {path, identity}}; an
//     existing directory without it that is not empty (a user's directory, an older run) is refused;
//   * one run: a fresh run refuses D once it holds any checkpoint — also a `latest` that dangles, or epoch-* /
//     step-* directories without `latest` — and a run.json of another config or cache (its norm_stats.json would
//     be another cache's). It may restart only the same run (same config hash and cache) that ended before its
//     first checkpoint. `--resume` refuses a D without run.json, a data.cache whose identity differs from the one
//     recorded (another file at the same path), and a dangling `latest`;
//   * locked: training rank 0 holds an exclusive flock(2) on D/run.lock from before it looks at D until the job
//     ends (the evaluation ranks' last epoch included: the lock travels with TrainSummary). The file records
//     pid, host and start time for the refusal message. The kernel drops a flock when its process dies, so a
//     lock file left by a kill -9 or a failed node is never a stale lock (flock is honoured across the nodes of
//     Lustre/GPFS/NFSv4 mounts; a filesystem without it is refused with one line rather than left unlocked).
// Every refusal is one line naming D and what was expected, before anything in D is written.
#pragma once
#include <memory>
#include <string>

namespace jwm {

struct RunIdentity {
  std::string config_hash;  // run_config_hash of the resolved config
  std::string cache_path;   // data.cache as given (messages only)
  std::string cache_id;     // run_cache_identity(data.cache)
};

// Content identity of a feature cache: "seal:<digest64>" for a file jwm sealed (the digest of every byte, which
// file_open checks), else "head-tail:<SHA-256 of the size and the first and last 64 KiB>".
std::string run_cache_identity(const std::string& cache_path);

// An exclusive flock on <run_dir>/run.lock, released by the destructor (or by the kernel when the process dies).
class RunDirLock {
 public:
  explicit RunDirLock(const std::string& run_dir);  // throws naming the holder (pid, host, since) if held
  ~RunDirLock();
  // Writes "pid P on HOST since UTC" into the lock file (what a refused contender prints). The trainer calls it
  // when the run starts, after every startup check, so a run refused at startup leaves the file as it was.
  void record_holder();
  RunDirLock(const RunDirLock&) = delete;
  RunDirLock& operator=(const RunDirLock&) = delete;

 private:
  int fd_ = -1;
};

// Rank 0 of a training run: creates run_dir (or checks the existing one), takes its lock, applies the rules of
// Note [Run directory ownership] and, for a fresh run, writes run.json. Returns the lock; nothing is written in
// run_dir when it throws (beyond creating an empty run_dir with its lock file).
std::shared_ptr<RunDirLock> run_dir_claim(const std::string& run_dir, const RunIdentity& id, bool resume);

}  // namespace jwm
