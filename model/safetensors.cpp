// safetensors.cpp — safetensors reader (mmap + full header validation) and atomic writer.
#include "model/safetensors.h"

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <bit>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <limits>
#include <nlohmann/json.hpp>
#include <set>

#include "base/check.h"
#include "base/file_atomic.h"
#include "base/file_identity.h"
#include "base/half.h"

static_assert(std::endian::native == std::endian::little, "safetensors data is little-endian; this host is not");

namespace jwm {

namespace {

constexpr uint64_t kMaxHeader = 100'000'000;  // huggingface/safetensors MAX_HEADER_SIZE

// numel of a shape, or -1 on a negative dim or int64 overflow.
int64_t checked_numel(const std::vector<int64_t>& shape) {
  int64_t n = 1;
  for (int64_t d : shape) {
    if (d < 0) return -1;
    if (d != 0 && n > std::numeric_limits<int64_t>::max() / d) return -1;
    n *= d;
  }
  return n;
}

// Parses the header JSON, rejecting duplicate keys at any level (nlohmann would silently keep the last).
nlohmann::json parse_header(const std::string& path, const char* p, size_t n) {
  std::vector<std::set<std::string>> keys;  // one key set per open object
  std::string dup;
  auto cb = [&](int, nlohmann::json::parse_event_t ev, nlohmann::json& parsed) {
    using E = nlohmann::json::parse_event_t;
    if (ev == E::object_start) keys.emplace_back();
    else if (ev == E::object_end) {
      if (!keys.empty()) keys.pop_back();
    } else if (ev == E::key && !keys.empty() && dup.empty()) {
      const auto& k = parsed.get_ref<const std::string&>();
      if (!keys.back().insert(k).second) dup = k;
    }
    return true;
  };
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(p, p + n, cb);
  } catch (const nlohmann::json::exception& e) {
    std::string what = e.what();
    std::replace(what.begin(), what.end(), '\n', ' ');
    JWM_FAIL("{}: safetensors header is not valid JSON ({})", path, what);
  }
  JWM_CHECK(dup.empty(), "{}: safetensors header has duplicate key '{}'", path, dup);
  return j;
}

}  // namespace

int64_t st_dtype_size(const std::string& dtype) {
  static const std::map<std::string, int64_t> sizes = {
      {"F64", 8}, {"F32", 4}, {"F16", 2},      {"BF16", 2},    {"I64", 8},  {"I32", 4}, {"I16", 2},
      {"I8", 1},  {"U64", 8}, {"U32", 4},      {"U16", 2},     {"U8", 1},   {"BOOL", 1}, {"F8_E4M3", 1},
      {"F8_E5M2", 1}};
  auto it = sizes.find(dtype);
  return it == sizes.end() ? 0 : it->second;
}

std::string st_shape_str(const std::vector<int64_t>& shape) {
  std::string s = "[";
  for (size_t i = 0; i < shape.size(); ++i) s += (i ? ", " : "") + std::to_string(shape[i]);
  return s + "]";
}

namespace {

// One tensor entry of the header: dtype, shape and data_offsets, each checked, and the bytes matching the shape.
StTensor st_tensor_parse(const std::string& path, const std::string& name, const nlohmann::json& e, int64_t buf_size) {
  JWM_CHECK(e.is_object(), "{}: tensor '{}': header entry is not a JSON object", path, name);
  JWM_CHECK(e.contains("dtype") && e["dtype"].is_string(), "{}: tensor '{}': missing string 'dtype'", path, name);
  JWM_CHECK(e.contains("shape") && e["shape"].is_array(), "{}: tensor '{}': missing array 'shape'", path, name);
  JWM_CHECK(e.contains("data_offsets") && e["data_offsets"].is_array() && e["data_offsets"].size() == 2,
            "{}: tensor '{}': missing 'data_offsets' [BEGIN, END]", path, name);
  for (const auto& [k, v] : e.items())
    JWM_CHECK(k == "dtype" || k == "shape" || k == "data_offsets", "{}: tensor '{}': unknown field '{}'", path, name,
              k);
  StTensor t;
  t.name = name;
  t.dtype = e["dtype"].get<std::string>();
  const int64_t es = st_dtype_size(t.dtype);
  JWM_CHECK(es > 0, "{}: tensor '{}': unknown dtype '{}'", path, name, t.dtype);
  for (const auto& d : e["shape"]) {
    JWM_CHECK(d.is_number_unsigned() || (d.is_number_integer() && d.get<int64_t>() >= 0),
              "{}: tensor '{}': shape entries must be non-negative integers", path, name);
    JWM_CHECK(d.get<uint64_t>() <= uint64_t(std::numeric_limits<int64_t>::max()), "{}: tensor '{}': dim too large",
              path, name);
    t.shape.push_back(d.get<int64_t>());
  }
  const auto& off = e["data_offsets"];
  for (const auto& o : off)
    JWM_CHECK(o.is_number_unsigned() || (o.is_number_integer() && o.get<int64_t>() >= 0),
              "{}: tensor '{}': data_offsets must be non-negative integers", path, name);
  const uint64_t begin = off[0].get<uint64_t>(), end = off[1].get<uint64_t>();
  JWM_CHECK(begin <= end && end <= uint64_t(buf_size),
            "{}: tensor '{}': data_offsets [{}, {}] outside the data buffer of {} bytes", path, name, begin, end,
            buf_size);
  const int64_t numel = checked_numel(t.shape);
  JWM_CHECK(numel >= 0 && numel <= std::numeric_limits<int64_t>::max() / es, "{}: tensor '{}': shape {} overflows",
            path, name, st_shape_str(t.shape));
  t.offset = int64_t(begin);
  t.nbytes = int64_t(end - begin);
  JWM_CHECK(t.nbytes == numel * es, "{}: tensor '{}': {} bytes in data_offsets but {} {} needs {}", path, name,
            t.nbytes, t.dtype, st_shape_str(t.shape), numel * es);
  return t;
}

// Sorts the tensors by data offset and checks that they cover the data buffer exactly once, in order; fills index.
void st_order_and_check_coverage(const std::string& path, std::vector<StTensor>& tensors,
                                 std::map<std::string, size_t>& index, int64_t buf_size) {
  std::stable_sort(tensors.begin(), tensors.end(), [](const StTensor& a, const StTensor& b) {
    return a.offset != b.offset ? a.offset < b.offset : a.nbytes < b.nbytes;
  });
  int64_t expect = 0;  // the buffer must be covered exactly once, in order
  for (size_t i = 0; i < tensors.size(); ++i) {
    const StTensor& t = tensors[i];
    JWM_CHECK(t.offset >= expect, "{}: tensor '{}' (bytes [{}, {})) overlaps tensor '{}'", path, t.name, t.offset,
              t.offset + t.nbytes, tensors[i - 1].name);
    JWM_CHECK(t.offset == expect, "{}: hole in the data buffer: bytes [{}, {}) before tensor '{}' are not indexed",
              path, expect, t.offset, t.name);
    expect = t.offset + t.nbytes;
    index[t.name] = i;
  }
  JWM_CHECK(expect == buf_size, "{}: data buffer has {} bytes but the tensors index only {}", path, buf_size, expect);
}

}  // namespace

SafetensorsFile::SafetensorsFile(const std::string& path) : path_(path) {
  const int fd = file_open_read("safetensors file", path);  // a FIFO is refused, not waited on (Note [Checked open])
  struct stat st{};
  if (::fstat(fd, &st) != 0) {
    const int err = errno;
    ::close(fd);
    JWM_FAIL("{}: cannot stat: {}", path, std::strerror(err));
  }
  map_size_ = st.st_size;
  if (map_size_ > 0) {
    void* m = ::mmap(nullptr, size_t(map_size_), PROT_READ, MAP_PRIVATE, fd, 0);
    int err = errno;
    ::close(fd);
    JWM_CHECK(m != MAP_FAILED, "{}: cannot mmap ({})", path, std::strerror(err));
    map_ = static_cast<const uint8_t*>(m);
  } else {
    ::close(fd);
  }
  try {
    JWM_CHECK(map_size_ >= 8, "{}: truncated safetensors file ({} bytes, need at least 8 for the header size)", path,
              map_size_);
    uint64_t n = 0;
    std::memcpy(&n, map_, 8);
    JWM_CHECK(n <= kMaxHeader, "{}: safetensors header size {} exceeds the limit {}", path, n, kMaxHeader);
    JWM_CHECK(n <= uint64_t(map_size_ - 8), "{}: safetensors header size {} exceeds the file ({} bytes after the size)",
              path, n, map_size_ - 8);
    JWM_CHECK(n >= 2 && map_[8] == '{', "{}: safetensors header does not start with '{{'", path);
    const nlohmann::json j = parse_header(path, reinterpret_cast<const char*>(map_ + 8), size_t(n));
    JWM_CHECK(j.is_object(), "{}: safetensors header is not a JSON object", path);
    buffer_ = map_ + 8 + n;
    const int64_t buf_size = map_size_ - 8 - int64_t(n);

    for (const auto& [name, e] : j.items()) {
      if (name == "__metadata__") {
        JWM_CHECK(e.is_object(), "{}: __metadata__ is not a JSON object", path);
        for (const auto& [k, v] : e.items()) {
          JWM_CHECK(v.is_string(), "{}: __metadata__ entry '{}' is not a string", path, k);
          metadata_[k] = v.get<std::string>();
        }
        continue;
      }
      tensors_.push_back(st_tensor_parse(path, name, e, buf_size));
    }
    st_order_and_check_coverage(path, tensors_, index_, buf_size);
  } catch (...) {
    if (map_) ::munmap(const_cast<uint8_t*>(map_), size_t(map_size_));
    map_ = nullptr;
    throw;
  }
}

SafetensorsFile::~SafetensorsFile() {
  if (map_) ::munmap(const_cast<uint8_t*>(map_), size_t(map_size_));
}

const StTensor* SafetensorsFile::find(const std::string& name) const {
  auto it = index_.find(name);
  return it == index_.end() ? nullptr : &tensors_[it->second];
}

const StTensor& SafetensorsFile::checked(const std::string& name, const std::vector<int64_t>& expect) const {
  const StTensor* t = find(name);
  JWM_CHECK(t, "{}: tensor '{}' not found (expected shape {})", path_, name, st_shape_str(expect));
  JWM_CHECK(t->shape == expect, "{}: tensor '{}' has shape {}, expected {}", path_, name, st_shape_str(t->shape),
            st_shape_str(expect));
  JWM_CHECK(t->dtype == "F32" || t->dtype == "F16" || t->dtype == "BF16" || t->dtype == "F64",
            "{}: tensor '{}' has dtype {}, expected a float dtype (F32, F16, BF16, F64)", path_, name, t->dtype);
  return *t;
}

namespace {
template <class Dst>
void convert(Dst* dst, const uint8_t* src, const std::string& dtype, int64_t n) {
  if (n == 0) return;  // dst may be null for an empty tensor
  // memcpy per element: the buffer need not be aligned for the element type.
  if (dtype == "F32") {
    if constexpr (std::is_same_v<Dst, float>) {
      std::memcpy(dst, src, size_t(n) * 4);
    } else {
      for (int64_t i = 0; i < n; ++i) {
        float v;
        std::memcpy(&v, src + 4 * i, 4);
        dst[i] = Dst(v);
      }
    }
  } else if (dtype == "F64") {
    if constexpr (std::is_same_v<Dst, double>) {
      std::memcpy(dst, src, size_t(n) * 8);
    } else {
      for (int64_t i = 0; i < n; ++i) {
        double v;
        std::memcpy(&v, src + 8 * i, 8);
        dst[i] = Dst(v);
      }
    }
  } else {
    const bool half = dtype == "F16";
    for (int64_t i = 0; i < n; ++i) {
      uint16_t h;
      std::memcpy(&h, src + 2 * i, 2);
      dst[i] = Dst(half ? f16_to_f32(h) : bf16_to_f32(h));
    }
  }
}
}  // namespace

void SafetensorsFile::read_f32(const std::string& name, float* dst, const std::vector<int64_t>& expect) const {
  const StTensor& t = checked(name, expect);
  convert(dst, data(t), t.dtype, t.nbytes / st_dtype_size(t.dtype));
}

void SafetensorsFile::read_f64(const std::string& name, double* dst, const std::vector<int64_t>& expect) const {
  const StTensor& t = checked(name, expect);
  convert(dst, data(t), t.dtype, t.nbytes / st_dtype_size(t.dtype));
}

void safetensors_write(const std::string& path, const std::vector<StWrite>& tensors,
                       const std::map<std::string, std::string>& metadata) {
  nlohmann::ordered_json h = nlohmann::ordered_json::object();
  if (!metadata.empty()) {
    nlohmann::ordered_json m = nlohmann::ordered_json::object();
    for (const auto& [k, v] : metadata) m[k] = v;
    h["__metadata__"] = m;
  }
  int64_t off = 0;
  std::set<std::string> seen;
  for (const StWrite& t : tensors) {
    JWM_CHECK(t.name != "__metadata__", "{}: tensor name '__metadata__' is reserved", path);
    JWM_CHECK(seen.insert(t.name).second, "{}: duplicate tensor name '{}'", path, t.name);
    const int64_t es = st_dtype_size(t.dtype);
    JWM_CHECK(es > 0, "{}: tensor '{}': unknown dtype '{}'", path, t.name, t.dtype);
    const int64_t numel = checked_numel(t.shape);
    JWM_CHECK(numel >= 0 && t.nbytes == numel * es, "{}: tensor '{}': {} bytes given but {} {} needs {}", path, t.name,
              t.nbytes, t.dtype, st_shape_str(t.shape), numel * es);
    JWM_CHECK(t.data || t.nbytes == 0, "{}: tensor '{}': null data", path, t.name);
    h[t.name] = {{"dtype", t.dtype}, {"shape", t.shape}, {"data_offsets", {off, off + t.nbytes}}};
    off += t.nbytes;
  }
  std::string hs = h.dump();
  hs.append((8 - hs.size() % 8) % 8, ' ');
  const uint64_t n = hs.size();

  const std::string tmp = file_partial_path(path);
  FILE* f = std::fopen(tmp.c_str(), "wb");
  JWM_CHECK(f, "{}: cannot create ({})", tmp, std::strerror(errno));
  bool ok = std::fwrite(&n, 8, 1, f) == 1 && std::fwrite(hs.data(), 1, hs.size(), f) == hs.size();
  for (const StWrite& t : tensors)
    if (ok && t.nbytes > 0) ok = std::fwrite(t.data, 1, size_t(t.nbytes), f) == size_t(t.nbytes);
  ok = (std::fflush(f) == 0) && ok;
  ok = (std::fclose(f) == 0) && ok;
  if (!ok) {
    std::remove(tmp.c_str());
    JWM_FAIL("{}: write failed ({})", tmp, std::strerror(errno));
  }
  file_publish(tmp, path);
}

}  // namespace jwm
