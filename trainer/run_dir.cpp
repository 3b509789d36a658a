// run_dir.cpp — run.json and run.lock (Note [Run directory ownership], trainer/run_dir.h).
#include "trainer/run_dir.h"

#include <fcntl.h>
#include <fmt/format.h>
#include <sys/file.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstring>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <vector>

#include "base/check.h"
#include "base/file_identity.h"
#include "base/sha256.h"
#include "data/hdf5_util.h"

namespace fs = std::filesystem;

namespace jwm {

namespace {

constexpr const char* kRunFormat = "jwm-run";

std::string host_name() {
  char h[256] = {};
  return ::gethostname(h, sizeof h - 1) == 0 ? std::string(h) : std::string("?");
}

std::string utc_now() {
  const std::time_t t = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char b[32];
  std::strftime(b, sizeof b, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return b;
}

// The checkpoints a fresh run must not overwrite: `latest` (even dangling: fs::exists follows it) or any
// epoch-* / step-* directory. "" if none.
std::string first_checkpoint(const fs::path& run) {
  const fs::path ck = run / "checkpoints";
  std::error_code ec;
  if (fs::symlink_status(ck / "latest", ec).type() != fs::file_type::not_found) return "checkpoints/latest";
  if (!fs::is_directory(ck, ec)) return "";
  for (const auto& e : fs::directory_iterator(ck, ec)) {
    const std::string n = e.path().filename().string();
    if (n.rfind("epoch-", 0) == 0 || n.rfind("step-", 0) == 0) return "checkpoints/" + n;
  }
  return "";
}

// `latest` -> X where X does not exist: what a deleted or moved checkpoint leaves. "" unless dangling.
std::string dangling_latest(const fs::path& run) {
  const fs::path l = run / "checkpoints" / "latest";
  std::error_code ec;
  if (!fs::is_symlink(l, ec) || fs::exists(l, ec)) return "";
  return fs::read_symlink(l, ec).string();
}

}  // namespace

std::string run_cache_identity(const std::string& cache_path) {
  if (const auto d = h5::file_seal_digest(cache_path)) return fmt::format("seal:{:016x}", *d);
  // unsealed (h5py-written, older jwm): the identity comm_agree_file compares across ranks
  std::ifstream f(cache_path, std::ios::binary);
  JWM_CHECK(f, "data.cache {}: cannot open", cache_path);
  f.seekg(0, std::ios::end);
  const int64_t size = f.tellg();
  Sha256 h;
  h.update(&size, sizeof size);
  std::vector<char> buf(std::size_t(std::min<int64_t>(size, 64 << 10)));
  f.seekg(0);
  f.read(buf.data(), std::streamsize(buf.size()));
  h.update(buf.data(), std::size_t(f.gcount()));
  if (size > int64_t(buf.size())) {
    f.seekg(size - int64_t(buf.size()));
    f.read(buf.data(), std::streamsize(buf.size()));
    h.update(buf.data(), std::size_t(f.gcount()));
  }
  JWM_CHECK(f || f.eof(), "data.cache {}: read failed", cache_path);
  return "head-tail:" + sha256_hex(h.digest());
}

RunDirLock::RunDirLock(const std::string& run_dir) {
  const std::string p = (fs::path(run_dir) / "run.lock").string();
  fd_ = ::open(p.c_str(), O_RDWR | O_CREAT | O_CLOEXEC | O_NOFOLLOW, 0644);
  JWM_CHECK(fd_ >= 0, "{}: run directory is not writable: cannot create {}: {}", run_dir, p, std::strerror(errno));
  if (::flock(fd_, LOCK_EX | LOCK_NB) != 0) {
    const int e = errno;
    char holder[512] = {};
    const ssize_t n = ::pread(fd_, holder, sizeof holder - 1, 0);
    ::close(fd_);
    fd_ = -1;
    std::string who(holder, std::size_t(std::max<ssize_t>(n, 0)));
    while (!who.empty() && (who.back() == '\n' || who.back() == ' ')) who.pop_back();
    JWM_CHECK(e != EWOULDBLOCK, "--run-dir {}: in use by another training ({}; lock {}): a run directory belongs to one "
              "run: wait for it to end or choose another --run-dir", run_dir,
              n > 0 ? who : std::string("starting up"), p);
    JWM_FAIL("{}: cannot lock: {} (the run directory's filesystem must support flock)", p, std::strerror(e));
  }
}

void RunDirLock::record_holder() {
  const std::string me = fmt::format("pid {} on {} since {}\n", ::getpid(), host_name(), utc_now());
  // informational only (the flock is the lock): a failed write leaves a refusal message without its holder
  if (::ftruncate(fd_, 0) == 0) (void)!::pwrite(fd_, me.data(), me.size(), 0);
}

RunDirLock::~RunDirLock() {
  if (fd_ >= 0) ::close(fd_);  // releases the flock; the file stays (removing it would race with a new opener)
}

std::shared_ptr<RunDirLock> run_dir_claim(const std::string& run_dir, const RunIdentity& id, bool resume) {
  const fs::path run(run_dir), rj_path = run / "run.json";
  std::error_code ec;
  const bool existed = fs::exists(run, ec);
  if (existed) {
    JWM_CHECK(fs::is_directory(run, ec), "--run-dir {}: exists and is not a directory", run_dir);
  } else {
    fs::create_directories(run, ec);
    JWM_CHECK(!ec, "{}: cannot create run directory: {}", run_dir, ec.message());
  }
  // not jwm's: refused before the lock file is made in it, and again under the lock (another run may have
  // marked it meanwhile)
  const auto check_marked = [&] {
    const bool marked = fs::symlink_status(rj_path, ec).type() != fs::file_type::not_found;
    if (!marked) {
      std::string other;
      for (const auto& e : fs::directory_iterator(run, ec))
        if (e.path().filename() != "run.lock") {
          other = e.path().filename().string();
          break;
        }
      JWM_CHECK(other.empty(), "--run-dir {}: an existing directory jwm did not create (no run.json; it holds '{}'): "
                "expected a new or empty directory, or a jwm run directory", run_dir, other);
      JWM_CHECK(!resume, "--resume: {} is not a jwm run directory (no run.json)", run_dir);
    }
    return marked;
  };
  check_marked();
  auto lock = std::make_shared<RunDirLock>(run_dir);  // from here on no other training looks at run_dir
  const bool marked = check_marked();
  nlohmann::json rj;
  if (marked) {
    file_check_regular("--run-dir", rj_path.string());
    std::ifstream f(rj_path);
    try {
      rj = nlohmann::json::parse(f);
      JWM_CHECK(rj.at("format").get<std::string>() == kRunFormat, "{}: format is not '{}'", rj_path.string(), kRunFormat);
      (void)rj.at("config_hash").get<std::string>(), (void)rj.at("cache").at("identity").get<std::string>();
    } catch (const nlohmann::json::exception& e) {
      JWM_FAIL("{}: malformed: {}", rj_path.string(), e.what());
    }
  }
  const auto recorded_cache = [&] {
    return fmt::format("{} (identity {})", rj["cache"].value("path", std::string("?")),
                       rj["cache"]["identity"].get<std::string>());
  };
  if (resume) {
    JWM_CHECK(rj["cache"]["identity"] == id.cache_id,
              "--resume: data.cache {} (identity {}) is not the cache this run was trained on, {} recorded in {}: "
              "expected the same cache", id.cache_path, id.cache_id, recorded_cache(), rj_path.string());
    const std::string d = dangling_latest(run);
    JWM_CHECK(d.empty(), "--resume: {}/checkpoints/latest -> {}: the checkpoint it points at does not exist (deleted "
              "or moved?): expected a complete checkpoint", run_dir, d);
    return lock;
  }
  if (const std::string ck = first_checkpoint(run); !ck.empty()) {
    const std::string d = dangling_latest(run);
    JWM_CHECK(d.empty(), "{}: holds an earlier run: checkpoints/latest -> {} (a checkpoint that no longer exists); a "
              "fresh run may not start over there: choose another --run-dir", run_dir, d);
    JWM_FAIL("{}: already holds a checkpoint ({}); pass --resume to continue it or choose another --run-dir", run_dir, ck);
  }
  if (marked) {
    // a run that ended before its first checkpoint may start again, if it is the same run
    JWM_CHECK(rj["cache"]["identity"] == id.cache_id,
              "--run-dir {}: belongs to a run on another cache, {} recorded in {}; data.cache is {} (identity {}): "
              "its norm_stats.json and logs are that run's: choose another --run-dir", run_dir, recorded_cache(),
              rj_path.string(), id.cache_path, id.cache_id);
    JWM_CHECK(rj["config_hash"] == id.config_hash,
              "--run-dir {}: belongs to a run with another resolved config (hash {} in {}, this run's {}): choose "
              "another --run-dir", run_dir, rj["config_hash"].get<std::string>().substr(0, 12), rj_path.string(),
              id.config_hash.substr(0, 12));
    return lock;
  }
  const nlohmann::json j{{"format", kRunFormat},
                         {"format_version", 1},
                         {"config_hash", id.config_hash},
                         {"cache", {{"path", id.cache_path}, {"identity", id.cache_id}}},
                         {"created", {{"host", host_name()}, {"pid", ::getpid()}, {"utc", utc_now()}}}};
  const std::string tmp = rj_path.string() + ".partial";
  {
    std::ofstream f(tmp, std::ios::trunc);
    f << j.dump(2) << '\n';
    f.close();
    JWM_CHECK(f, "{}: write failed", tmp);
  }
  file_fsync(tmp);
  fs::rename(tmp, rj_path, ec);
  JWM_CHECK(!ec, "{}: cannot rename from {}: {}", rj_path.string(), tmp, ec.message());
  return lock;
}

}  // namespace jwm
