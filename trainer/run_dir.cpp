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

// The JSON value at key of object o (where names it in messages), of the type is_t checks, or a one-line error.
template <class Is>
const nlohmann::json& json_field(const nlohmann::json& o, const char* key, const std::string& where, const char* type,
                                 Is is_t) {
  const auto it = o.find(key);
  JWM_CHECK(it != o.end(), "{}: no \"{}\": expected a jwm run.json", where, key);
  JWM_CHECK(is_t(*it), "{}: \"{}\" is {}: expected {}", where, key, it->type_name(), type);
  return *it;
}

bool is_string(const nlohmann::json& v) { return v.is_string(); }
bool is_object(const nlohmann::json& v) { return v.is_object(); }

// 1 .. 2^31 - 1, an integer (a float, 1e999 or a negative number is not a pid)
bool pid_valid(int64_t pid) { return pid >= 1 && pid <= 0x7fffffff; }
bool is_pid(const nlohmann::json& v) {
  if (v.is_number_unsigned()) return v.get<uint64_t>() >= 1 && v.get<uint64_t>() <= 0x7fffffffu;  // 2^64 - 1 too
  return v.is_number_integer() && pid_valid(v.get<int64_t>());
}

// YYYY-MM-DDTHH:MM:SSZ, as utc_now writes it
bool is_utc(std::string_view t) {
  static constexpr std::string_view shape = "dddd-dd-ddTdd:dd:ddZ";
  if (t.size() != shape.size()) return false;
  for (std::size_t i = 0; i < t.size(); ++i)
    if (shape[i] == 'd' ? (t[i] < '0' || t[i] > '9') : t[i] != shape[i]) return false;
  return true;
}

}  // namespace

RunRecord run_dir_parse_json(std::string_view bytes, const std::string& path) {
  JWM_CHECK(bytes.size() <= kRunJsonMaxBytes, "{}: {} bytes: expected a run.json of at most {} bytes", path,
            bytes.size(), kRunJsonMaxBytes);
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(bytes);
  } catch (const nlohmann::json::exception& e) {
    JWM_FAIL("{}: malformed: {}", path, e.what());
  }
  JWM_CHECK(j.is_object(), "{}: is a JSON {}: expected an object (a jwm run.json)", path, j.type_name());
  JWM_CHECK(json_field(j, "format", path, "a string", is_string).get<std::string>() == kRunFormat,
            "{}: format is not '{}'", path, kRunFormat);
  if (const auto v = j.find("format_version"); v != j.end())
    JWM_CHECK(v->is_number_integer() && v->get<int64_t>() == 1, "{}: format_version {}: expected 1", path, v->dump());
  RunRecord r;
  r.config_hash = json_field(j, "config_hash", path, "a string", is_string).get<std::string>();
  const std::string cwhere = path + ": cache";
  const nlohmann::json& c = json_field(j, "cache", path, "an object", is_object);
  r.cache_id = json_field(c, "identity", cwhere, "a string", is_string).get<std::string>();
  r.cache_path = c.contains("path") ? json_field(c, "path", cwhere, "a string", is_string).get<std::string>() : "?";
  if (j.contains("created")) {
    const std::string where = path + ": created";
    const nlohmann::json& cr = json_field(j, "created", path, "an object", is_object);
    r.created_pid = json_field(cr, "pid", where, "an integer in 1 .. 2^31 - 1", is_pid).get<int64_t>();
    r.created_host = json_field(cr, "host", where, "a string", is_string).get<std::string>();
    r.created_utc = json_field(cr, "utc", where, "a string", is_string).get<std::string>();
  }
  return r;
}

RunLockHolder run_dir_parse_lock(std::string_view bytes, const std::string& path) {
  constexpr const char* expected = "expected one line 'pid P on HOST since YYYY-MM-DDTHH:MM:SSZ'";
  JWM_CHECK(bytes.size() <= kRunLockMaxBytes, "{}: {} bytes: {}", path, bytes.size(), expected);
  if (!bytes.empty() && bytes.back() == '\n') bytes.remove_suffix(1);
  // "pid", P, "on", HOST, "since", UTC: six fields split at single spaces
  std::vector<std::string_view> f;
  for (std::size_t at = 0;;) {
    const std::size_t sp = bytes.find(' ', at);
    f.push_back(bytes.substr(at, sp == std::string_view::npos ? std::string_view::npos : sp - at));
    if (sp == std::string_view::npos || f.size() > 6) break;
    at = sp + 1;
  }
  JWM_CHECK(f.size() == 6 && f[0] == "pid" && f[2] == "on" && f[4] == "since", "{}: '{}': {}", path, bytes, expected);
  RunLockHolder h;
  const std::string_view pid = f[1];
  JWM_CHECK(!pid.empty() && pid.size() <= 10 && pid[0] != '0' &&
                std::all_of(pid.begin(), pid.end(), [](char c) { return c >= '0' && c <= '9'; }),
            "{}: pid '{}': expected a decimal integer in 1 .. 2^31 - 1", path, pid);
  h.pid = std::stoll(std::string(pid));  // at most 10 digits: no overflow
  JWM_CHECK(pid_valid(h.pid), "{}: pid {}: expected a decimal integer in 1 .. 2^31 - 1", path, h.pid);
  JWM_CHECK(!f[3].empty() && std::all_of(f[3].begin(), f[3].end(),
                                         [](char c) { return static_cast<unsigned char>(c) > 0x20 && c != 0x7f; }),
            "{}: host '{}': expected a host name", path, f[3]);
  JWM_CHECK(is_utc(f[5]), "{}: since '{}': expected a UTC time YYYY-MM-DDTHH:MM:SSZ", path, f[5]);
  h.host = f[3], h.since = f[5];
  return h;
}

nlohmann::json run_dir_record_to_json(const RunRecord& r) {
  nlohmann::json j{{"format", kRunFormat},
                   {"format_version", 1},
                   {"config_hash", r.config_hash},
                   {"cache", {{"path", r.cache_path}, {"identity", r.cache_id}}}};
  if (r.created_pid != 0) j["created"] = {{"host", r.created_host}, {"pid", r.created_pid}, {"utc", r.created_utc}};
  return j;
}

std::string run_lock_holder_describe(const RunLockHolder& h) {
  return fmt::format("pid {} on {} since {}", h.pid, h.host, h.since);
}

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
    char holder[kRunLockMaxBytes + 1] = {};  // one byte more than a holder line may have: run_dir_parse_lock refuses it
    const ssize_t n = ::pread(fd_, holder, sizeof holder, 0);
    ::close(fd_);
    fd_ = -1;
    std::string who = "starting up";  // holds the lock, has not recorded itself yet
    if (n > 0) {
      try {
        who = run_lock_holder_describe(run_dir_parse_lock(std::string_view(holder, std::size_t(n)), p));
      } catch (const Error& err) {
        who = fmt::format("holder not recorded: {}", err.what());
      }
    }
    JWM_CHECK(e != EWOULDBLOCK, "--run-dir {}: in use by another training ({}; lock {}): a run directory belongs to one "
              "run: wait for it to end or choose another --run-dir", run_dir, who, p);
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
  RunRecord rj;
  if (marked) {
    file_check_regular("--run-dir", rj_path.string());
    const std::uintmax_t size = fs::file_size(rj_path, ec);
    JWM_CHECK(!ec && size <= kRunJsonMaxBytes, "{}: {} bytes: expected a run.json of at most {} bytes",
              rj_path.string(), ec ? std::string("unknown size, ") + ec.message() : std::to_string(size),
              kRunJsonMaxBytes);
    rj = run_dir_parse_json(file_read_all("--run-dir", rj_path.string()), rj_path.string());
  }
  const auto recorded_cache = [&] { return fmt::format("{} (identity {})", rj.cache_path, rj.cache_id); };
  if (resume) {
    JWM_CHECK(rj.cache_id == id.cache_id,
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
    JWM_CHECK(rj.cache_id == id.cache_id,
              "--run-dir {}: belongs to a run on another cache, {} recorded in {}; data.cache is {} (identity {}): "
              "its norm_stats.json and logs are that run's: choose another --run-dir", run_dir, recorded_cache(),
              rj_path.string(), id.cache_path, id.cache_id);
    JWM_CHECK(rj.config_hash == id.config_hash,
              "--run-dir {}: belongs to a run with another resolved config (hash {} in {}, this run's {}): choose "
              "another --run-dir", run_dir, rj.config_hash.substr(0, 12), rj_path.string(),
              id.config_hash.substr(0, 12));
    return lock;
  }
  const nlohmann::json j =
      run_dir_record_to_json(RunRecord{id.config_hash, id.cache_path, id.cache_id, ::getpid(), host_name(), utc_now()});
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
