// run_dir.h — a run directory belongs to one run: jwm creates and marks it (run.json) and locks it while it trains.
// defines: RunIdentity, RunRecord, RunLockHolder, RunDirLock, run_cache_identity, run_dir_parse_json,
//          run_dir_record_to_json, run_dir_parse_lock, run_lock_holder_describe, run_dir_claim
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
#include <cstdint>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <string_view>

namespace jwm {

struct RunIdentity {
  std::string config_hash;  // run_config_hash of the resolved config
  std::string cache_path;   // data.cache as given (messages only)
  std::string cache_id;     // run_cache_identity(data.cache)
};

// run.json of a run directory, as jwm wrote it.
struct RunRecord {
  std::string config_hash;  // run_config_hash of the run's resolved config
  std::string cache_path;   // data.cache as given ("?" if not recorded; messages only)
  std::string cache_id;     // run_cache_identity of that cache
  // who created the directory (informational): 0 / "" when run.json has no "created"
  int64_t created_pid = 0;
  std::string created_host, created_utc;
};

// The holder line of run.lock, "pid P on HOST since YYYY-MM-DDTHH:MM:SSZ" (RunDirLock::record_holder).
struct RunLockHolder {
  int64_t pid = 0;    // 1 .. 2^31 - 1
  std::string host;   // gethostname, "?" if unknown; no spaces or control characters
  std::string since;  // UTC, as above
};

constexpr std::size_t kRunJsonMaxBytes = 1 << 20;  // a real run.json is under 1 KiB (plus the cache path)
constexpr std::size_t kRunLockMaxBytes = 1024;     // a holder line: pid, a host name (<= 255), a time

// The bytes of a run.json (path names it in errors): a JSON object with format "jwm-run", format_version 1 if
// given, config_hash and cache.identity strings, cache.path a string if given, created {host, pid, utc} with a
// pid in 1 .. 2^31 - 1 if given. Anything else, or more than kRunJsonMaxBytes, is a one-line jwm::Error naming
// path and the key. Pure: no file is touched (fuzzed by tests/fuzz/fuzz_run_dir.cpp).
RunRecord run_dir_parse_json(std::string_view bytes, const std::string& path);

// run.json's content for r (what run_dir_claim writes; "created" only if r.created_pid != 0). run_dir_parse_json
// of its dump gives r back.
nlohmann::json run_dir_record_to_json(const RunRecord& r);

// The bytes of run.lock (one holder line, an optional trailing newline): the holder, or a one-line jwm::Error
// naming path and what was expected. Empty bytes (a holder still starting up) are an error too: the caller
// tells that case apart. Pure, like run_dir_parse_json.
RunLockHolder run_dir_parse_lock(std::string_view bytes, const std::string& path);

// "pid P on HOST since UTC": the holder line record_holder writes and a refused contender prints.
std::string run_lock_holder_describe(const RunLockHolder& h);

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
