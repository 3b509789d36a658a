// hdf5_util.cpp — RAII + checked HDF5 helpers (see hdf5_util.h).
#include "data/hdf5_util.h"

#include <fcntl.h>
#include <poll.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <csignal>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <mutex>
#include <set>
#include <thread>

#include "base/check.h"
#include "base/digest64.h"
#include "base/file_identity.h"

// libFuzzer (via the sanitizers) registers a death callback that writes a crash artifact; a probe child must
// not run it (its death is an expected outcome reported by the parent). Null outside sanitized builds.
extern "C" void __sanitizer_set_death_callback(void (*)(void)) __attribute__((weak));

namespace jwm::h5 {
namespace {

// IEEE binary16 little-endian, built the way h5py builds it so h5py maps it to numpy float16.
hid_t half_type() {
  static hid_t t = [] {
    hid_t x = H5Tcopy(H5T_IEEE_F32LE);
    H5Tset_fields(x, 15, 10, 5, 0, 10);
    H5Tset_size(x, 2);
    H5Tset_ebias(x, 15);
    return x;
  }();
  return t;
}

hid_t mem_type(Dtype d) {
  switch (d) {
    case Dtype::u8: return H5T_NATIVE_UINT8;
    case Dtype::u16: return H5T_NATIVE_UINT16;
    case Dtype::i32: return H5T_NATIVE_INT32;
    case Dtype::i64: return H5T_NATIVE_INT64;
    case Dtype::f16: return half_type();
    case Dtype::f32: return H5T_NATIVE_FLOAT;
    case Dtype::f64: return H5T_NATIVE_DOUBLE;
  }
  return -1;
}

hid_t file_type(Dtype d) {
  switch (d) {
    case Dtype::u8: return H5T_STD_U8LE;
    case Dtype::u16: return H5T_STD_U16LE;
    case Dtype::i32: return H5T_STD_I32LE;
    case Dtype::i64: return H5T_STD_I64LE;
    case Dtype::f16: return half_type();
    case Dtype::f32: return H5T_IEEE_F32LE;
    case Dtype::f64: return H5T_IEEE_F64LE;
  }
  return -1;
}

// Maps a stored type to a Dtype; returns false for anything we never write.
bool classify(hid_t t, Dtype* out) {
  H5T_class_t c = H5Tget_class(t);
  std::size_t sz = H5Tget_size(t);
  if (c == H5T_INTEGER) {
    bool sgn = H5Tget_sign(t) == H5T_SGN_2;
    if (!sgn && sz == 1) return *out = Dtype::u8, true;
    if (!sgn && sz == 2) return *out = Dtype::u16, true;
    if (sgn && sz == 4) return *out = Dtype::i32, true;
    if (sgn && sz == 8) return *out = Dtype::i64, true;
    return false;
  }
  if (c == H5T_FLOAT) {
    if (sz == 2) return *out = Dtype::f16, true;
    if (sz == 4) return *out = Dtype::f32, true;
    if (sz == 8) return *out = Dtype::f64, true;
  }
  return false;
}

std::string describe_type(hid_t t) {
  Dtype d;
  if (classify(t, &d)) return dtype_name(d);
  switch (H5Tget_class(t)) {
    case H5T_INTEGER: return fmt::format("integer of {} bytes", H5Tget_size(t));
    case H5T_FLOAT: return fmt::format("float of {} bytes", H5Tget_size(t));
    case H5T_STRING: return "string";
    case H5T_COMPOUND: return "compound";
    default: return "unsupported type";
  }
}

std::string dims_str(const std::vector<hsize_t>& d) {
  std::string s = "(";
  for (std::size_t i = 0; i < d.size(); ++i) s += (i ? ", " : "") + std::to_string(d[i]);
  return s + ")";
}

std::string expect_str(const std::vector<int64_t>& d) {
  std::string s = "(";
  for (std::size_t i = 0; i < d.size(); ++i) s += (i ? ", " : "") + (d[i] < 0 ? std::string("*") : std::to_string(d[i]));
  return s + ")";
}

Handle open_dset(const Loc& parent, const std::string& name) {
  JWM_CHECK(exists(parent, name), "{}: key {}: missing dataset", parent.file, parent.child_key(name));
  Handle d(H5Dopen2(parent.id(), name.c_str(), H5P_DEFAULT));
  JWM_CHECK(d.valid(), "{}: key {}: cannot open as a dataset", parent.file, parent.child_key(name));
  return d;
}

Handle open_attr(const Loc& loc, const std::string& name) {
  JWM_CHECK(attr_exists(loc, name), "{}: key {}: missing attribute '{}'", loc.file, loc.key, name);
  Handle a(H5Aopen(loc.id(), name.c_str(), H5P_DEFAULT));
  JWM_CHECK(a.valid(), "{}: key {}: cannot open attribute '{}'", loc.file, loc.key, name);
  return a;
}

Handle scalar_attr_for_write(const Loc& loc, const std::string& name, hid_t type, hid_t space) {
  if (attr_exists(loc, name))
    JWM_CHECK(H5Adelete(loc.id(), name.c_str()) >= 0, "{}: key {}: cannot replace attribute '{}'", loc.file,
              loc.key, name);
  Handle a(H5Acreate2(loc.id(), name.c_str(), type, space, H5P_DEFAULT, H5P_DEFAULT));
  JWM_CHECK(a.valid(), "{}: key {}: cannot create attribute '{}'", loc.file, loc.key, name);
  return a;
}

// Why an H5Dread failed, as far as we can tell: with a checksum, a mismatch is the likely cause.
std::string read_failure_cause(const DsetInfo& info) {
  return info.checksum ? "Fletcher-32 checksum mismatch or corrupt chunk (the file is damaged)"
                       : "file truncated or corrupt (this dataset carries no checksum)";
}


// ---- the seal (first 32 bytes of the 512-byte user block) ----
constexpr hsize_t kSealBytes = 512;
constexpr unsigned char kHdf5Signature[8] = {0x89, 'H', 'D', 'F', '\r', '\n', 0x1a, '\n'};
constexpr char kSealMagic[8] = {'J', 'W', 'M', 'S', 'E', 'A', 'L', '1'};
struct SealRecord {
  char magic[8];
  uint64_t size;    // file size when sealed
  uint64_t digest;  // Digest64 of bytes [512, size)
  uint64_t check;   // Digest64 of the 24 bytes above: a damaged record is "not sealed", never a false mismatch
};
static_assert(sizeof(SealRecord) == 32);

uint64_t seal_record_check(const SealRecord& r) {
  Digest64 d(0x5EA1);
  d.update(&r, offsetof(SealRecord, check));
  return d.digest();
}
SealRecord seal_record_make(uint64_t size, uint64_t digest) {
  SealRecord r;
  std::memcpy(r.magic, kSealMagic, 8);
  r.size = size, r.digest = digest;
  r.check = seal_record_check(r);
  return r;
}
bool seal_record_valid(const SealRecord& r) {
  return std::memcmp(r.magic, kSealMagic, 8) == 0 && r.check == seal_record_check(r);
}
bool seal_read(const std::string& path, SealRecord* r) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC | O_NONBLOCK);  // a FIFO reads as no seal, never blocks
  if (fd < 0) return false;
  const bool ok = ::pread(fd, r, sizeof *r, 0) == ssize_t(sizeof *r);
  ::close(fd);
  return ok;
}
void seal_clear(const std::string& path) {
  const int fd = ::open(path.c_str(), O_RDWR | O_CLOEXEC);
  JWM_CHECK(fd >= 0, "{}: cannot open for writing: {}", path, std::strerror(errno));
  const SealRecord zero{};
  const bool ok = ::pwrite(fd, &zero, sizeof zero, 0) == ssize_t(sizeof zero);
  ::close(fd);
  JWM_CHECK(ok, "{}: cannot remove the seal before writing", path);
}

// ---- the isolated probe ----
// Runs in the forked child only: walks every object the way the readers will and returns "" or what is
// damaged. Errors (not crashes) in objects it cannot even open are left to the parent's own checks.
struct Walker {
  std::set<haddr_t> seen;  // object addresses: corrupt files can hold hard-link cycles
  std::string bad;
  std::vector<unsigned char> buf;

  bool attrs(hid_t obj, const std::string& key) {
    H5O_info_t oi;
    if (H5Oget_info2(obj, &oi, H5O_INFO_NUM_ATTRS) < 0) return fail(key, "cannot read its object header");
    for (hsize_t i = 0; i < oi.num_attrs; ++i) {
      Handle a(H5Aopen_by_idx(obj, ".", H5_INDEX_NAME, H5_ITER_INC, i, H5P_DEFAULT, H5P_DEFAULT));
      if (!a.valid()) return fail(key, fmt::format("cannot open attribute {}", i));
      Handle t(H5Aget_type(a.get())), sp(H5Aget_space(a.get()));
      if (!t.valid() || !sp.valid()) return fail(key, fmt::format("attribute {}: unreadable type or shape", i));
      const hssize_t n = H5Sget_simple_extent_npoints(sp.get());
      const std::size_t es = H5Tget_size(t.get());
      if (n < 0 || es == 0 || double(n) * double(es) > double(64 << 20)) continue;  // refused by the readers
      buf.resize(std::size_t(n) * es + 16);
      if (H5Aread(a.get(), t.get(), buf.data()) < 0) return fail(key, fmt::format("attribute {}: unreadable", i));
      if (H5Tis_variable_str(t.get()) > 0) {  // free what the library allocated
        H5Dvlen_reclaim(t.get(), sp.get(), H5P_DEFAULT, buf.data());
      }
    }
    return true;
  }
  bool fail(const std::string& key, const std::string& what) {
    bad = fmt::format("key {}: {} (damaged file)", key, what);
    return false;
  }
  bool dataset(hid_t d, const std::string& key) {
    Handle t(H5Dget_type(d)), sp(H5Dget_space(d)), pl(H5Dget_create_plist(d));
    if (!t.valid() || !sp.valid() || !pl.valid()) return fail(key, "unreadable type, shape or layout");
    const int nf = H5Pget_nfilters(pl.get());
    for (int i = 0; i < nf; ++i) {
      unsigned flags = 0, cd[8];
      size_t ncd = 8;
      char name[64];
      unsigned fc = 0;
      if (H5Pget_filter2(pl.get(), unsigned(i), &flags, &ncd, cd, sizeof name, name, &fc) < 0)
        return fail(key, "unreadable filter pipeline");
    }
    if (H5Pget_layout(pl.get()) == H5D_CHUNKED) {
      hsize_t cdims[32];
      if (H5Pget_chunk(pl.get(), 32, cdims) < 0) return fail(key, "unreadable chunk shape");
    }
    (void)H5Dget_storage_size(d);
    const int rank = H5Sget_simple_extent_ndims(sp.get());
    if (rank < 0 || rank > 32) return fail(key, "unreadable shape");
    if (H5Tget_class(t.get()) == H5T_VLEN || H5Tis_variable_str(t.get()) > 0) return true;  // jwm writes none
    const std::size_t es = H5Tget_size(t.get());
    hsize_t dims[32] = {};
    H5Sget_simple_extent_dims(sp.get(), dims, nullptr);
    if (rank == 0) {
      buf.resize(es + 16);
      return H5Dread(d, t.get(), H5S_ALL, H5S_ALL, H5P_DEFAULT, buf.data()) >= 0 || fail(key, "unreadable value");
    }
    double row = double(es);
    for (int k = 1; k < rank; ++k) row *= double(dims[k]);
    if (row == 0 || dims[0] == 0) return true;
    if (row > double(256 << 20)) return true;  // rows this large are refused by the readers' shape checks
    const hsize_t per = std::max<hsize_t>(1, hsize_t(double(32 << 20) / row));
    for (hsize_t r0 = 0; r0 < dims[0]; r0 += per) {
      hsize_t start[32] = {}, count[32];
      std::copy(dims, dims + rank, count);
      start[0] = r0, count[0] = std::min(per, dims[0] - r0);
      Handle fsp(H5Scopy(sp.get())), msp(H5Screate_simple(rank, count, nullptr));
      if (H5Sselect_hyperslab(fsp.get(), H5S_SELECT_SET, start, nullptr, count, nullptr) < 0) return fail(key, "bad shape");
      buf.resize(std::size_t(double(count[0]) * row) + 16);
      if (H5Dread(d, t.get(), msp.get(), fsp.get(), H5P_DEFAULT, buf.data()) < 0)
        return fail(key, fmt::format("rows {}..{} unreadable (checksum mismatch or damaged storage)", r0, r0 + count[0]));
    }
    return true;
  }
  bool object(hid_t parent, const std::string& name, const std::string& key, int depth) {
    if (depth > 64) return fail(key, "groups nested deeper than 64");
    Handle o(H5Oopen(parent, name.c_str(), H5P_DEFAULT));
    if (!o.valid()) return fail(key, "cannot open");
    H5O_info_t oi;
    if (H5Oget_info2(o.get(), &oi, H5O_INFO_BASIC) < 0) return fail(key, "cannot read its object header");
    if (!seen.insert(oi.addr).second) return true;
    if (!attrs(o.get(), key)) return false;
    if (oi.type == H5O_TYPE_DATASET) return dataset(o.get(), key);
    if (oi.type != H5O_TYPE_GROUP) return true;
    H5G_info_t gi;
    if (H5Gget_info(o.get(), &gi) < 0) return fail(key, "cannot list the group");
    for (hsize_t i = 0; i < gi.nlinks; ++i) {
      char nm[1024];
      const ssize_t n = H5Lget_name_by_idx(o.get(), ".", H5_INDEX_NAME, H5_ITER_INC, i, nm, sizeof nm, H5P_DEFAULT);
      if (n < 0 || n >= ssize_t(sizeof nm)) return fail(key, fmt::format("link {}: unreadable name", i));
      H5L_info_t li;
      if (H5Lget_info(o.get(), nm, &li, H5P_DEFAULT) < 0) return fail(key, fmt::format("link '{}': unreadable", nm));
      if (li.type != H5L_TYPE_HARD) continue;  // soft and external links: the readers follow none
      const std::string child = fmt::format("{}/{}", key == "/" ? "" : key, nm);
      if (!object(o.get(), nm, child, depth + 1)) return false;
    }
    return true;
  }
};

std::string probe_walk(const std::string& path) {
  if (H5Fis_hdf5(path.c_str()) <= 0) return "";  // the parent reports "not an HDF5 file"
  Handle f(H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT));
  if (!f.valid()) return "";  // the parent reports "cannot open"
  Walker w;
  w.object(f.get(), ".", "/", 0);
  return w.bad;
}

struct Probe {
  std::string crash;   // the library crashed or hung in the child
  std::string damage;  // the walk found an unreadable object
};

// Seconds a probe may take before the file counts as damaged: a damaged file can make the library loop.
// JWM_H5_PROBE_SECONDS (a positive integer; default 60) is the base; a slow full read (16 MB/s) is added.
int64_t probe_base_seconds() {
  static const int64_t s = [] {
    const char* e = std::getenv("JWM_H5_PROBE_SECONDS");
    if (!e || !*e) return int64_t(60);
    char* end = nullptr;
    const long long v = std::strtoll(e, &end, 10);
    JWM_CHECK(*end == 0 && v >= 1 && v <= 86400, "JWM_H5_PROBE_SECONDS='{}': expected an integer in 1..86400", e);
    return int64_t(v);
  }();
  return s;
}

Probe probe_isolated(const std::string& path, int64_t base_seconds) {
  int fds[2];
  JWM_CHECK(::pipe2(fds, O_CLOEXEC) == 0, "{}: cannot create a pipe for the HDF5 probe: {}", path, std::strerror(errno));
  std::fflush(nullptr);  // the child leaves by _exit, but buffered output must not be written twice
  const pid_t pid = ::fork();
  if (pid < 0) {
    ::close(fds[0]), ::close(fds[1]);
    JWM_FAIL("{}: cannot fork the HDF5 probe: {}", path, std::strerror(errno));
  }
  if (pid == 0) {
    ::close(fds[0]);
    if (__sanitizer_set_death_callback) __sanitizer_set_death_callback(nullptr);
    for (int sig : {SIGSEGV, SIGBUS, SIGABRT, SIGFPE, SIGILL}) std::signal(sig, SIG_DFL);
    std::string r = "ok";
    try {
      r += probe_walk(path);
    } catch (...) {
    }
    r.resize(std::min<std::size_t>(r.size(), 1000));
    (void)!::write(fds[1], r.data(), r.size());
    ::_exit(0);
  }
  ::close(fds[1]);
  std::error_code ec;
  const uintmax_t size = std::filesystem::file_size(path, ec);
  const auto limit = std::chrono::seconds(base_seconds + (ec ? 0 : int64_t(size >> 24)));  // + 16 MB/s
  const auto t0 = std::chrono::steady_clock::now();
  int status = 0;
  pid_t done = 0;
  std::string msg;
  char b[1024];
  for (;;) {
    pollfd pf{fds[0], POLLIN, 0};
    if (::poll(&pf, 1, 20) > 0) {
      const ssize_t n = ::read(fds[0], b, sizeof b);
      if (n > 0) msg.append(b, std::size_t(n));
    }
    done = ::waitpid(pid, &status, WNOHANG);
    if (done == pid || (done < 0 && errno != EINTR)) break;
    if (std::chrono::steady_clock::now() - t0 > limit) {
      ::kill(pid, SIGKILL);
      ::waitpid(pid, &status, 0);
      ::close(fds[0]);
      return {fmt::format("HDF5 did not finish reading the file within {} s (damaged metadata?)", limit.count()), ""};
    }
  }
  for (ssize_t n; (n = ::read(fds[0], b, sizeof b)) > 0;) msg.append(b, std::size_t(n));
  ::close(fds[0]);
  if (done == pid && WIFEXITED(status) && WEXITSTATUS(status) == 0 && msg.rfind("ok", 0) == 0) return {"", msg.substr(2)};
  const std::string how = done == pid && WIFSIGNALED(status) ? fmt::format("signal {}", WTERMSIG(status))
                                                              : fmt::format("status {}", WEXITSTATUS(status));
  return {fmt::format("damaged metadata: the HDF5 library crashed ({}) reading it in a separate process", how), ""};
}

// For a file that failed its seal: what a probe finds, as a suffix of the error.
std::string probe_detail(const std::string& path) {
  // the file is refused either way: spend at most a few seconds looking for the damaged object
  const Probe p = probe_isolated(path, std::min<int64_t>(5, probe_base_seconds()));
  if (!p.crash.empty()) return "; " + p.crash;
  if (!p.damage.empty()) return "; " + p.damage;
  return "";
}

}  // namespace

void Handle::reset() {
  if (id_ < 0) return;
  switch (H5Iget_type(id_)) {
    case H5I_FILE: H5Fclose(id_); break;
    case H5I_GROUP: H5Gclose(id_); break;
    case H5I_DATASET: H5Dclose(id_); break;
    case H5I_ATTR: H5Aclose(id_); break;
    case H5I_DATASPACE: H5Sclose(id_); break;
    case H5I_DATATYPE: H5Tclose(id_); break;
    case H5I_GENPROP_LST: H5Pclose(id_); break;
    default: break;
  }
  id_ = -1;
}

std::string Loc::child_key(const std::string& name) const {
  return key == "/" ? "/" + name : key + "/" + name;
}

const char* dtype_name(Dtype d) {
  switch (d) {
    case Dtype::u8: return "uint8";
    case Dtype::u16: return "uint16";
    case Dtype::i32: return "int32";
    case Dtype::i64: return "int64";
    case Dtype::f16: return "float16";
    case Dtype::f32: return "float32";
    case Dtype::f64: return "float64";
  }
  return "?";
}

std::size_t dtype_size(Dtype d) {
  switch (d) {
    case Dtype::u8: return 1;
    case Dtype::u16: case Dtype::f16: return 2;
    case Dtype::i32: case Dtype::f32: return 4;
    case Dtype::i64: case Dtype::f64: return 8;
  }
  return 0;
}

void silence_errors() {
  static std::once_flag once;
  std::call_once(once, [] { H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr); });
}

Loc file_create(const std::string& path) {
  silence_errors();
  Handle fcpl(H5Pcreate(H5P_FILE_CREATE));
  JWM_CHECK(fcpl.valid() && H5Pset_userblock(fcpl.get(), kSealBytes) >= 0, "{}: cannot set the HDF5 user block", path);
  Handle f(H5Fcreate(path.c_str(), H5F_ACC_TRUNC, fcpl.get(), H5P_DEFAULT));
  JWM_CHECK(f.valid(), "{}: cannot create HDF5 file (directory missing or not writable?)", path);
  return Loc{std::move(f), path, "/"};
}

void file_seal(const std::string& path) {
  const int fd = ::open(path.c_str(), O_RDWR | O_CLOEXEC);
  JWM_CHECK(fd >= 0, "{}: cannot open to seal: {}", path, std::strerror(errno));
  struct stat st {};
  unsigned char head[kSealBytes + 8] = {};
  const bool ok = ::fstat(fd, &st) == 0 && ::pread(fd, head, sizeof head, 0) == ssize_t(sizeof head);
  if (!ok || std::memcmp(head + kSealBytes, kHdf5Signature, 8) != 0) {
    ::close(fd);
    JWM_FAIL("{}: cannot seal: expected an HDF5 file with jwm's {}-byte user block", path, kSealBytes);
  }
  const SealRecord r = seal_record_make(uint64_t(st.st_size), digest64_file_range(path, kSealBytes, uint64_t(st.st_size)));
  const bool wrote = ::pwrite(fd, &r, sizeof r, 0) == ssize_t(sizeof r);
  const int e = errno;
  ::close(fd);
  JWM_CHECK(wrote, "{}: cannot write the seal: {}", path, std::strerror(e));
}

bool file_is_sealed(const std::string& path) {
  SealRecord r;
  return seal_read(path, &r) && seal_record_valid(r);
}

std::optional<uint64_t> file_seal_digest(const std::string& path) {
  SealRecord r;
  if (!seal_read(path, &r) || !seal_record_valid(r)) return std::nullopt;
  return r.digest;
}

Loc file_open(const std::string& path, bool writable) {
  silence_errors();
  JWM_CHECK(std::filesystem::exists(path), "{}: file not found", path);
  file_check_regular("HDF5 file", path);  // before anything opens it: a FIFO would block forever
  SealRecord r;
  if (seal_read(path, &r) && seal_record_valid(r)) {
    const uint64_t size = std::filesystem::file_size(path);
    if (size != r.size) {
      JWM_FAIL("{}: damaged: {} bytes, but jwm sealed it at {} bytes (truncated or appended to){}", path, size,
               r.size, probe_detail(path));
    }
    if (digest64_file_range(path, kSealBytes, size) != r.digest)
      JWM_FAIL("{}: damaged: its content does not match the digest jwm sealed it with{}", path, probe_detail(path));
    if (writable) seal_clear(path);
  } else {
    const Probe p = probe_isolated(path, probe_base_seconds());
    JWM_CHECK(p.crash.empty(), "{}: {} (this file carries no jwm seal)", path, p.crash);
    JWM_CHECK(p.damage.empty(), "{}: {}", path, p.damage);
  }
  JWM_CHECK(H5Fis_hdf5(path.c_str()) > 0, "{}: not an HDF5 file (corrupt or truncated header)", path);
  Handle f(H5Fopen(path.c_str(), writable ? H5F_ACC_RDWR : H5F_ACC_RDONLY, H5P_DEFAULT));
  JWM_CHECK(f.valid(), "{}: cannot open HDF5 file{} (truncated or corrupt?)", path, writable ? " for writing" : "");
  return Loc{std::move(f), path, "/"};
}

void file_flush(const Loc& f) {
  JWM_CHECK(H5Fflush(f.id(), H5F_SCOPE_GLOBAL) >= 0, "{}: flush failed", f.file);
}

bool exists(const Loc& loc, const std::string& name) {
  htri_t r = H5Lexists(loc.id(), name.c_str(), H5P_DEFAULT);
  JWM_CHECK(r >= 0, "{}: key {}: cannot query link (corrupt file?)", loc.file, loc.child_key(name));
  return r > 0;
}

Loc group_create(const Loc& parent, const std::string& name) {
  // No modification times in object headers: the same writes give the same bytes (reproducible caches).
  Handle gcpl(H5Pcreate(H5P_GROUP_CREATE));
  H5Pset_obj_track_times(gcpl.get(), 0);
  Handle g(H5Gcreate2(parent.id(), name.c_str(), H5P_DEFAULT, gcpl.get(), H5P_DEFAULT));
  JWM_CHECK(g.valid(), "{}: key {}: cannot create group", parent.file, parent.child_key(name));
  return Loc{std::move(g), parent.file, parent.child_key(name)};
}

Loc group_open(const Loc& parent, const std::string& name) {
  JWM_CHECK(exists(parent, name), "{}: key {}: missing group", parent.file, parent.child_key(name));
  Handle g(H5Gopen2(parent.id(), name.c_str(), H5P_DEFAULT));
  JWM_CHECK(g.valid(), "{}: key {}: expected a group", parent.file, parent.child_key(name));
  return Loc{std::move(g), parent.file, parent.child_key(name)};
}

std::vector<std::string> group_children(const Loc& g) {
  H5G_info_t info;
  JWM_CHECK(H5Gget_info(g.id(), &info) >= 0, "{}: key {}: cannot list group", g.file, g.key);
  std::vector<std::string> names;
  for (hsize_t i = 0; i < info.nlinks; ++i) {
    ssize_t n = H5Lget_name_by_idx(g.id(), ".", H5_INDEX_NAME, H5_ITER_INC, i, nullptr, 0, H5P_DEFAULT);
    JWM_CHECK(n >= 0, "{}: key {}: cannot read link name {}", g.file, g.key, i);
    std::string s(static_cast<std::size_t>(n) + 1, '\0');
    H5Lget_name_by_idx(g.id(), ".", H5_INDEX_NAME, H5_ITER_INC, i, s.data(), s.size(), H5P_DEFAULT);
    s.resize(static_cast<std::size_t>(n));
    names.push_back(std::move(s));
  }
  std::sort(names.begin(), names.end());
  return names;
}

bool attr_exists(const Loc& loc, const std::string& name) {
  htri_t r = H5Aexists(loc.id(), name.c_str());
  JWM_CHECK(r >= 0, "{}: key {}: cannot query attribute '{}'", loc.file, loc.key, name);
  return r > 0;
}

void attr_write_str(const Loc& loc, const std::string& name, const std::string& v) {
  Handle t(H5Tcopy(H5T_C_S1));
  H5Tset_size(t.get(), H5T_VARIABLE);
  H5Tset_cset(t.get(), H5T_CSET_UTF8);
  Handle sp(H5Screate(H5S_SCALAR));
  Handle a = scalar_attr_for_write(loc, name, t.get(), sp.get());
  const char* p = v.c_str();
  JWM_CHECK(H5Awrite(a.get(), t.get(), &p) >= 0, "{}: key {}: cannot write attribute '{}'", loc.file, loc.key, name);
}

void attr_write_i64(const Loc& loc, const std::string& name, int64_t v) {
  Handle sp(H5Screate(H5S_SCALAR));
  Handle a = scalar_attr_for_write(loc, name, H5T_STD_I64LE, sp.get());
  JWM_CHECK(H5Awrite(a.get(), H5T_NATIVE_INT64, &v) >= 0, "{}: key {}: cannot write attribute '{}'", loc.file,
            loc.key, name);
}

void attr_write_f64(const Loc& loc, const std::string& name, double v) {
  Handle sp(H5Screate(H5S_SCALAR));
  Handle a = scalar_attr_for_write(loc, name, H5T_IEEE_F64LE, sp.get());
  JWM_CHECK(H5Awrite(a.get(), H5T_NATIVE_DOUBLE, &v) >= 0, "{}: key {}: cannot write attribute '{}'", loc.file,
            loc.key, name);
}

void attr_write_f32_vec(const Loc& loc, const std::string& name, const std::vector<float>& v) {
  hsize_t n = v.size();
  Handle sp(H5Screate_simple(1, &n, nullptr));
  Handle a = scalar_attr_for_write(loc, name, H5T_IEEE_F32LE, sp.get());
  JWM_CHECK(H5Awrite(a.get(), H5T_NATIVE_FLOAT, v.data()) >= 0, "{}: key {}: cannot write attribute '{}'",
            loc.file, loc.key, name);
}

std::string attr_read_str(const Loc& loc, const std::string& name) {
  Handle a = open_attr(loc, name);
  Handle t(H5Aget_type(a.get()));
  JWM_CHECK(H5Tget_class(t.get()) == H5T_STRING, "{}: key {}: attribute '{}': expected a string, got {}", loc.file,
            loc.key, name, describe_type(t.get()));
  Handle sp(H5Aget_space(a.get()));
  JWM_CHECK(H5Sget_simple_extent_npoints(sp.get()) == 1, "{}: key {}: attribute '{}': expected a scalar string",
            loc.file, loc.key, name);
  if (H5Tis_variable_str(t.get()) > 0) {
    Handle mt(H5Tcopy(H5T_C_S1));
    H5Tset_size(mt.get(), H5T_VARIABLE);
    H5Tset_cset(mt.get(), H5Tget_cset(t.get()));
    char* p = nullptr;
    JWM_CHECK(H5Aread(a.get(), mt.get(), &p) >= 0, "{}: key {}: cannot read attribute '{}'", loc.file, loc.key, name);
    std::string s = p ? p : "";
    H5free_memory(p);
    return s;
  }
  std::size_t sz = H5Tget_size(t.get());
  std::string s(sz, '\0');
  JWM_CHECK(H5Aread(a.get(), t.get(), s.data()) >= 0, "{}: key {}: cannot read attribute '{}'", loc.file, loc.key,
            name);
  s.resize(std::strlen(s.c_str()));
  return s;
}

int attr_read_dim(const Loc& loc, const std::string& name, const std::string& path) {
  const int64_t v = attr_read_i64(loc, name);
  JWM_CHECK(v >= 0 && v < (1 << 24), "{}: key /: attribute '{}': expected a non-negative size, got {}", path, name, v);
  return static_cast<int>(v);
}

int64_t attr_read_i64(const Loc& loc, const std::string& name) {
  Handle a = open_attr(loc, name);
  Handle t(H5Aget_type(a.get()));
  JWM_CHECK(H5Tget_class(t.get()) == H5T_INTEGER, "{}: key {}: attribute '{}': expected an integer, got {}",
            loc.file, loc.key, name, describe_type(t.get()));
  Handle sp(H5Aget_space(a.get()));
  JWM_CHECK(H5Sget_simple_extent_npoints(sp.get()) == 1, "{}: key {}: attribute '{}': expected a scalar", loc.file,
            loc.key, name);
  int64_t v = 0;
  JWM_CHECK(H5Aread(a.get(), H5T_NATIVE_INT64, &v) >= 0, "{}: key {}: cannot read attribute '{}'", loc.file,
            loc.key, name);
  return v;
}

double attr_read_f64(const Loc& loc, const std::string& name) {
  Handle a = open_attr(loc, name);
  Handle t(H5Aget_type(a.get()));
  H5T_class_t c = H5Tget_class(t.get());
  JWM_CHECK(c == H5T_FLOAT || c == H5T_INTEGER, "{}: key {}: attribute '{}': expected a number, got {}", loc.file,
            loc.key, name, describe_type(t.get()));
  Handle sp(H5Aget_space(a.get()));
  JWM_CHECK(H5Sget_simple_extent_npoints(sp.get()) == 1, "{}: key {}: attribute '{}': expected a scalar", loc.file,
            loc.key, name);
  double v = 0;
  JWM_CHECK(H5Aread(a.get(), H5T_NATIVE_DOUBLE, &v) >= 0, "{}: key {}: cannot read attribute '{}'", loc.file,
            loc.key, name);
  return v;
}

std::vector<float> attr_read_f32_vec(const Loc& loc, const std::string& name, std::size_t expect_n) {
  Handle a = open_attr(loc, name);
  Handle t(H5Aget_type(a.get()));
  JWM_CHECK(H5Tget_class(t.get()) == H5T_FLOAT, "{}: key {}: attribute '{}': expected float values, got {}",
            loc.file, loc.key, name, describe_type(t.get()));
  Handle sp(H5Aget_space(a.get()));
  hssize_t n = H5Sget_simple_extent_npoints(sp.get());
  JWM_CHECK(n == static_cast<hssize_t>(expect_n), "{}: key {}: attribute '{}': expected {} values, got {}", loc.file,
            loc.key, name, expect_n, n);
  std::vector<float> v(expect_n);
  JWM_CHECK(H5Aread(a.get(), H5T_NATIVE_FLOAT, v.data()) >= 0, "{}: key {}: cannot read attribute '{}'", loc.file,
            loc.key, name);
  return v;
}

namespace {
Handle dset_create(const Loc& parent, const std::string& name, const DsetSpec& spec, bool* any_zero_out) {
  const std::string key = parent.child_key(name);
  Handle sp(H5Screate_simple(static_cast<int>(spec.dims.size()), spec.dims.data(), nullptr));
  JWM_CHECK(sp.valid(), "{}: key {}: bad dataspace {}", parent.file, key, dims_str(spec.dims));
  Handle dcpl(H5Pcreate(H5P_DATASET_CREATE));
  bool any_zero = std::any_of(spec.dims.begin(), spec.dims.end(), [](hsize_t d) { return d == 0; });
  if (!spec.chunk.empty() && !any_zero) {
    JWM_CHECK(spec.chunk.size() == spec.dims.size(), "{}: key {}: chunk rank != data rank", parent.file, key);
    JWM_CHECK(H5Pset_chunk(dcpl.get(), static_cast<int>(spec.chunk.size()), spec.chunk.data()) >= 0,
              "{}: key {}: bad chunk shape {}", parent.file, key, dims_str(spec.chunk));
    if (spec.deflate > 0)
      JWM_CHECK(H5Pset_deflate(dcpl.get(), static_cast<unsigned>(spec.deflate)) >= 0,
                "{}: key {}: cannot set deflate {}", parent.file, key, spec.deflate);
    // Checksum of the stored (compressed) chunk: a flipped byte anywhere in the data fails the read.
    JWM_CHECK(H5Pset_fletcher32(dcpl.get()) >= 0, "{}: key {}: cannot set the Fletcher-32 filter", parent.file, key);
  }
  // Never fill then overwrite: we always write every element, and the fill pass costs a full write.
  H5Pset_fill_time(dcpl.get(), H5D_FILL_TIME_NEVER);
  H5Pset_obj_track_times(dcpl.get(), 0);
  Handle d(H5Dcreate2(parent.id(), name.c_str(), file_type(spec.dtype), sp.get(), H5P_DEFAULT, dcpl.get(),
                      H5P_DEFAULT));
  JWM_CHECK(d.valid(), "{}: key {}: cannot create dataset (exists already?)", parent.file, key);
  *any_zero_out = any_zero;
  return d;
}
}  // namespace

void dset_write(const Loc& parent, const std::string& name, const DsetSpec& spec, const void* data) {
  bool any_zero = false;
  Handle d = dset_create(parent, name, spec, &any_zero);
  if (!any_zero)
    JWM_CHECK(H5Dwrite(d.get(), mem_type(spec.dtype), H5S_ALL, H5S_ALL, H5P_DEFAULT, data) >= 0,
              "{}: key {}: write failed (disk full?)", parent.file, parent.child_key(name));
}

DsetWriter::DsetWriter(const Loc& parent, const std::string& name, const DsetSpec& spec)
    : file_(parent.file), key_(parent.child_key(name)), spec_(spec) {
  JWM_CHECK(!spec.dims.empty(), "{}: key {}: row writer needs an array", file_, key_);
  bool any_zero = false;
  d_ = dset_create(parent, name, spec, &any_zero);
}

void DsetWriter::write_rows(int64_t row0, int64_t n, const void* data) {
  JWM_CHECK(row0 >= 0 && n >= 0 && row0 + n <= static_cast<int64_t>(spec_.dims[0]),
            "{}: key {}: rows [{}, {}) out of range [0, {})", file_, key_, row0, row0 + n, spec_.dims[0]);
  if (n == 0) return;
  std::vector<hsize_t> start(spec_.dims.size(), 0), count = spec_.dims;
  start[0] = static_cast<hsize_t>(row0);
  count[0] = static_cast<hsize_t>(n);
  Handle fsp(H5Dget_space(d_.get()));
  H5Sselect_hyperslab(fsp.get(), H5S_SELECT_SET, start.data(), nullptr, count.data(), nullptr);
  Handle msp(H5Screate_simple(static_cast<int>(count.size()), count.data(), nullptr));
  JWM_CHECK(H5Dwrite(d_.get(), mem_type(spec_.dtype), msp.get(), fsp.get(), H5P_DEFAULT, data) >= 0,
            "{}: key {}: write failed (disk full?)", file_, key_);
}

int64_t group_count(const Loc& g) {
  H5G_info_t gi{};
  JWM_CHECK(H5Gget_info(g.id(), &gi) >= 0, "{}: key {}: cannot read the group (corrupt file?)", g.file, g.key);
  return static_cast<int64_t>(gi.nlinks);
}

DsetInfo dset_info(const Loc& parent, const std::string& name) {
  Handle d = open_dset(parent, name);
  Handle t(H5Dget_type(d.get()));
  DsetInfo info{};
  JWM_CHECK(classify(t.get(), &info.dtype), "{}: key {}: unsupported element type {}", parent.file,
            parent.child_key(name), describe_type(t.get()));
  Handle sp(H5Dget_space(d.get()));
  int rank = H5Sget_simple_extent_ndims(sp.get());
  JWM_CHECK(rank >= 0, "{}: key {}: cannot read shape", parent.file, parent.child_key(name));
  info.dims.resize(static_cast<std::size_t>(rank));
  H5Sget_simple_extent_dims(sp.get(), info.dims.data(), nullptr);
  Handle dcpl(H5Dget_create_plist(d.get()));
  if (dcpl.valid()) {
    info.chunked = H5Pget_layout(dcpl.get()) == H5D_CHUNKED;
    const int nf = H5Pget_nfilters(dcpl.get());
    for (int i = 0; i < nf; ++i) {
      unsigned flags = 0, cd[8];
      size_t ncd = 8;
      if (H5Pget_filter2(dcpl.get(), static_cast<unsigned>(i), &flags, &ncd, cd, 0, nullptr, nullptr) ==
          H5Z_FILTER_FLETCHER32)
        info.checksum = true;
    }
  }
  return info;
}

std::vector<hsize_t> dset_expect(const Loc& parent, const std::string& name, Dtype dtype,
                                 const std::vector<int64_t>& expect) {
  DsetInfo info = dset_info(parent, name);
  const std::string key = parent.child_key(name);
  JWM_CHECK(info.dtype == dtype, "{}: key {}: expected {}, got {}", parent.file, key, dtype_name(dtype),
            dtype_name(info.dtype));
  bool ok = info.dims.size() == expect.size();
  for (std::size_t i = 0; ok && i < expect.size(); ++i)
    ok = expect[i] < 0 || static_cast<int64_t>(info.dims[i]) == expect[i];
  JWM_CHECK(ok, "{}: key {}: expected shape {}, got {}", parent.file, key, expect_str(expect), dims_str(info.dims));
  return info.dims;
}

void dset_read(const Loc& parent, const std::string& name, Dtype dtype, void* out) {
  DsetInfo info = dset_info(parent, name);
  const std::string key = parent.child_key(name);
  JWM_CHECK(info.dtype == dtype, "{}: key {}: expected {}, got {}", parent.file, key, dtype_name(dtype),
            dtype_name(info.dtype));
  bool any_zero = std::any_of(info.dims.begin(), info.dims.end(), [](hsize_t d) { return d == 0; });
  if (any_zero) return;
  Handle d = open_dset(parent, name);
  JWM_CHECK(H5Dread(d.get(), mem_type(dtype), H5S_ALL, H5S_ALL, H5P_DEFAULT, out) >= 0,
            "{}: key {}: read failed: {}", parent.file, key, read_failure_cause(info));
}

void dset_read_rows(const Loc& parent, const std::string& name, Dtype dtype, const std::vector<int64_t>& rows,
                    void* out) {
  DsetInfo info = dset_info(parent, name);
  const std::string key = parent.child_key(name);
  JWM_CHECK(info.dtype == dtype, "{}: key {}: expected {}, got {}", parent.file, key, dtype_name(dtype),
            dtype_name(info.dtype));
  JWM_CHECK(!info.dims.empty(), "{}: key {}: expected an array, got a scalar", parent.file, key);
  std::size_t row_bytes = dtype_size(dtype);
  for (std::size_t i = 1; i < info.dims.size(); ++i) row_bytes *= info.dims[i];
  Handle d = open_dset(parent, name);
  Handle fsp(H5Dget_space(d.get()));
  std::vector<hsize_t> start(info.dims.size(), 0), count = info.dims;
  auto* dst = static_cast<uint8_t*>(out);
  // Runs of consecutive rows read as one hyperslab; the output keeps the caller's order (and duplicates).
  for (std::size_t i = 0; i < rows.size();) {
    std::size_t j = i + 1;
    while (j < rows.size() && rows[j] == rows[j - 1] + 1) ++j;
    JWM_CHECK(rows[i] >= 0 && rows[j - 1] < static_cast<int64_t>(info.dims[0]),
              "{}: key {}: row {} out of range [0, {})", parent.file, key, rows[i] < 0 ? rows[i] : rows[j - 1],
              info.dims[0]);
    start[0] = static_cast<hsize_t>(rows[i]);
    count[0] = j - i;
    H5Sselect_hyperslab(fsp.get(), H5S_SELECT_SET, start.data(), nullptr, count.data(), nullptr);
    Handle msp(H5Screate_simple(static_cast<int>(count.size()), count.data(), nullptr));
    JWM_CHECK(H5Dread(d.get(), mem_type(dtype), msp.get(), fsp.get(), H5P_DEFAULT, dst) >= 0,
              "{}: key {}: read failed: {}", parent.file, key, read_failure_cause(info));
    dst += row_bytes * (j - i);
    i = j;
  }
}

void object_copy(const Loc& src, const std::string& src_name, const Loc& dst, const std::string& dst_name) {
  JWM_CHECK(exists(src, src_name), "{}: key {}: missing object", src.file, src.child_key(src_name));
  JWM_CHECK(H5Ocopy(src.id(), src_name.c_str(), dst.id(), dst_name.c_str(), H5P_DEFAULT, H5P_DEFAULT) >= 0,
            "{}: key {}: cannot copy to {} key {}", src.file, src.child_key(src_name), dst.file,
            dst.child_key(dst_name));
}

std::vector<uint8_t> dset_read_bytes(const Loc& parent, const std::string& name) {
  DsetInfo info = dset_info(parent, name);
  std::size_t n = dtype_size(info.dtype);
  for (hsize_t v : info.dims) n *= v;
  std::vector<uint8_t> buf(n);
  if (n) dset_read(parent, name, info.dtype, buf.data());
  return buf;
}

}  // namespace jwm::h5
