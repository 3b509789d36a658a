// hdf5_util.cpp — RAII + checked HDF5 helpers (see hdf5_util.h).
#include "data/hdf5_util.h"

#include <algorithm>
#include <cstring>
#include <filesystem>
#include <mutex>

#include "base/check.h"
#include "base/file_identity.h"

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
  Handle f(H5Fcreate(path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT));
  JWM_CHECK(f.valid(), "{}: cannot create HDF5 file (directory missing or not writable?)", path);
  return Loc{std::move(f), path, "/"};
}

Loc file_open(const std::string& path, bool writable) {
  silence_errors();
  JWM_CHECK(std::filesystem::exists(path), "{}: file not found", path);
  file_check_regular("HDF5 file", path);  // before H5Fis_hdf5 opens it: a FIFO would block forever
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
