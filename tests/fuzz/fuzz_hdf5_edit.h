// fuzz_hdf5_edit.h — structure-aware HDF5 inputs for the trajectory and feature-cache harnesses: the fuzz bytes
// are a base file choice plus a list of edits (set/delete attributes, replace/delete/rename datasets and groups,
// new values, shapes and element types), applied with libhdf5 to a copy of a valid jwm file, which is then sealed.
// defines: fuzz_hdf5_edited_input
//
// Why: the raw-byte harnesses (fuzz_trajectory_file, fuzz_feature_cache_file) hand arbitrary bytes to the reader,
// which (Note in data/hdf5_util.h) walks every unsealed file in a forked child first, because libhdf5 crashes on
// damaged metadata: ~100 ms per input under ASan, ~400 inputs per 45 s CI run. What jwm's own parser decides —
// keys, attribute types and values, shapes, dtypes, counts, NaNs, episode numbering — is reached far faster with
// well-formed HDF5 metadata and arbitrary content: a sealed file is read in-process (digest, then libhdf5), no
// fork, ~1 ms per input. The crash isolation itself stays tested at file level: the *_file harnesses replay their
// corpus and regressions once per CI run, and tests/data/test_hdf5_util.cpp reads tests/fuzz/known-hdf5/.
#pragma once
#include <hdf5.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <limits>
#include <set>
#include <string>
#include <vector>

#include "data/hdf5_util.h"
#include "tests/fuzz/fuzz_util.h"

namespace jwm {
namespace fuzz_edit {

// The fuzz bytes, consumed front to back; exhausted reads give 0.
struct Bytes {
  const uint8_t* p;
  size_t n;
  uint8_t u8() { return n ? (--n, *p++) : 0; }
  uint16_t u16() { return uint16_t(u8() | (u8() << 8)); }
  bool more() const { return n > 0; }
};

// Values a reader must refuse or survive: boundaries, non-finite, huge, negative.
inline double interesting(Bytes& b) {
  static const double v[] = {0, 1, -1, 2, 3, 4, 7, 8, 16, 0.5, -0.5, 1e-300, 1e300, 65504, 65520, 2147483647.0,
                             2147483648.0, 4294967296.0, 9.2233720368547758e18, -9.2233720368547758e18,
                             std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity(),
                             -std::numeric_limits<double>::infinity(), 1.0 / 3, 255, 256, 1e-45, 12, 64, 224};
  const uint8_t k = b.u8();
  if (k < 2 * std::size(v)) return v[k % std::size(v)];
  return double(int16_t(b.u16()));  // small integers, both signs
}

// Conversions without undefined behaviour: non-finite and out-of-range values saturate.
inline int64_t to_i64(double v) {
  if (std::isnan(v)) return 0;
  return v >= 9.2e18 ? INT64_MAX : v <= -9.2e18 ? INT64_MIN : int64_t(v);
}
inline float to_f32(double v) {
  if (std::isfinite(v) && std::fabs(v) > double(std::numeric_limits<float>::max()))
    return std::copysign(std::numeric_limits<float>::infinity(), float(v > 0 ? 1 : -1));
  return float(v);
}

struct Base {
  std::vector<char> bytes;
  std::vector<std::string> names;  // every link and attribute name in the file: the keys the reader looks for
};

// Valid sealed jwm files of a format (the *_file harness's seed corpus), loaded once.
inline const std::vector<Base>& bases(const char* corpus_dir) {
  static const std::vector<Base> all = [&] {
    std::vector<Base> out;
    // HDF5 allocates ~1 MB of zeroed metadata-cache state per open file and, above its free-list limits, returns
    // it to malloc at close: under ASan every open then faults in fresh pages (most of an input's time). Without
    // limits the free lists keep those blocks for the next input's opens.
    H5set_free_list_limits(-1, -1, -1, -1, -1, -1);
    const std::filesystem::path dir = std::filesystem::path(JWM_SOURCE_DIR) / "tests/fuzz/corpus" / corpus_dir;
    std::vector<std::filesystem::path> files;
    for (const auto& e : std::filesystem::directory_iterator(dir)) files.push_back(e.path());
    std::sort(files.begin(), files.end());
    for (const auto& f : files) {
      if (!h5::file_is_sealed(f.string())) continue;  // an unsealed seed would take the forked probe
      Base b;
      std::ifstream in(f, std::ios::binary);
      b.bytes.assign(std::istreambuf_iterator<char>(in), {});
      std::set<std::string> names;
      h5::silence_errors();
      const hid_t fid = H5Fopen(f.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
      auto on_obj = [](hid_t o, const char* name, const H5O_info_t*, void* d) -> herr_t {
        auto* s = static_cast<std::set<std::string>*>(d);
        const std::string full = name;
        s->insert(full.substr(full.rfind('/') + 1));
        hid_t obj = H5Oopen(o, name, H5P_DEFAULT);
        if (obj >= 0) {
          hsize_t idx = 0;
          H5Aiterate2(obj, H5_INDEX_NAME, H5_ITER_INC, &idx,
                      [](hid_t, const char* an, const H5A_info_t*, void* dd) -> herr_t {
                        static_cast<std::set<std::string>*>(dd)->insert(an);
                        return 0;
                      },
                      d);
          H5Oclose(obj);
        }
        return 0;
      };
      if (fid >= 0) {
        H5Ovisit2(fid, H5_INDEX_NAME, H5_ITER_INC, on_obj, &names, H5O_INFO_BASIC);
        H5Fclose(fid);
      }
      names.erase(".");
      names.erase("");
      for (const char* extra : {"000000", "000001", "000002", "000009", "999999", "x", "episodes", "complete"})
        names.insert(extra);
      b.names.assign(names.begin(), names.end());
      out.push_back(std::move(b));
    }
    if (out.empty()) {
      std::fprintf(stderr, "fuzz: no sealed seed file in %s (bash tests/fuzz/make_corpus.sh <jwm>)\n", dir.c_str());
      std::abort();  // the harness is broken, not a finding
    }
    return out;
  }();
  return all;
}

// Every group and dataset path of the open file ("/" first).
inline std::vector<std::pair<std::string, bool>> objects(hid_t fid) {
  std::vector<std::pair<std::string, bool>> out{{"/", true}};
  H5Ovisit2(fid, H5_INDEX_NAME, H5_ITER_INC,
            [](hid_t, const char* name, const H5O_info_t* oi, void* d) -> herr_t {
              if (std::strcmp(name, ".") != 0)
                static_cast<std::vector<std::pair<std::string, bool>>*>(d)->push_back(
                    {std::string("/") + name, oi->type == H5O_TYPE_GROUP});
              return 0;
            },
            &out, H5O_INFO_BASIC);
  return out;
}

inline std::string parent_of(const std::string& p) {
  const auto k = p.rfind('/');
  return k == 0 ? "/" : p.substr(0, k);
}
inline std::string leaf_of(const std::string& p) { return p.substr(p.rfind('/') + 1); }

// One dataset of the fuzzed dtype and shape, every element from the interesting values (cycled).
inline void write_dataset(const h5::Loc& parent, const std::string& name, Bytes& b, const std::vector<hsize_t>& old_dims) {
  static const h5::Dtype types[] = {h5::Dtype::u8, h5::Dtype::u16, h5::Dtype::i32, h5::Dtype::i64,
                                    h5::Dtype::f16, h5::Dtype::f32, h5::Dtype::f64};
  h5::DsetSpec spec;
  spec.dtype = types[b.u8() % std::size(types)];
  const uint8_t shape = b.u8();
  if (shape < 128 && !old_dims.empty()) {  // the old shape, maybe one dim changed
    spec.dims = old_dims;
    if (shape & 1) spec.dims[(shape >> 1) % spec.dims.size()] = b.u8() % 9;
  } else {
    const int rank = 1 + shape % 4;
    for (int k = 0; k < rank; ++k) spec.dims.push_back(b.u8() % 9);
  }
  hsize_t n = 1;
  for (hsize_t d : spec.dims) n *= d;
  if (n > (1 << 16)) return;  // keep each input small and fast
  if (n > 0 && (b.u8() & 1)) {
    spec.chunk = spec.dims;
    spec.deflate = b.u8() & 1;
  }
  std::vector<double> pattern;
  for (int k = 0, m = 1 + b.u8() % 4; k < m; ++k) pattern.push_back(interesting(b));
  const std::size_t es = h5::dtype_size(spec.dtype);
  std::vector<uint8_t> buf(std::size_t(n) * es + 1);
  for (hsize_t i = 0; i < n; ++i) {
    const double v = pattern[std::size_t(i % pattern.size())];
    uint8_t* o = buf.data() + std::size_t(i) * es;
    const double c = std::isfinite(v) ? v : 0;
    switch (spec.dtype) {
      case h5::Dtype::u8: { uint8_t x = uint8_t(to_i64(std::fmod(c, 256))); std::memcpy(o, &x, 1); break; }
      case h5::Dtype::u16: case h5::Dtype::f16: {
        uint16_t x = spec.dtype == h5::Dtype::f16 ? uint16_t(b.u16()) : uint16_t(to_i64(std::fmod(c, 65536)));
        std::memcpy(o, &x, 2);
        break;
      }
      case h5::Dtype::i32: { int32_t x = int32_t(std::clamp<int64_t>(to_i64(c), INT32_MIN, INT32_MAX)); std::memcpy(o, &x, 4); break; }
      case h5::Dtype::i64: { int64_t x = to_i64(c); std::memcpy(o, &x, 8); break; }
      case h5::Dtype::f32: { float x = to_f32(v); std::memcpy(o, &x, 4); break; }
      case h5::Dtype::f64: std::memcpy(o, &v, 8); break;
    }
  }
  h5::dset_write(parent, name, spec, buf.data());
}

// Applies the edits of b to the open file: at most 12, each a no-op when it does not apply.
inline void apply(const h5::Loc& f, const Base& base, Bytes& b) {
  for (int step = 0; step < 12 && b.more(); ++step) {
    const auto objs = objects(f.id());
    const auto& [path, is_group] = objs[b.u8() % objs.size()];
    const std::string& name = base.names[b.u16() % base.names.size()];
    const uint8_t op = b.u8() % 8;
    const h5::Loc obj{h5::Handle(H5Oopen(f.id(), path.c_str(), H5P_DEFAULT)), f.file, path};
    if (!obj.h.valid()) continue;
    switch (op) {
      case 0: h5::attr_write_i64(obj, name, to_i64(interesting(b))); break;
      case 1: h5::attr_write_f64(obj, name, interesting(b)); break;
      case 2: {
        std::string s;
        for (int k = 0, m = b.u8() % 12; k < m; ++k) s += char(b.u8());
        if (b.u8() & 1) s = name;  // a known name as a value (env names, dtype names)
        h5::attr_write_str(obj, name, s);
        break;
      }
      case 3: {
        std::vector<float> v;
        for (int k = 0, m = b.u8() % 9; k < m; ++k) v.push_back(to_f32(interesting(b)));
        h5::attr_write_f32_vec(obj, name, v);
        break;
      }
      case 4: {  // delete an attribute of the object, by name
        if (H5Aexists(obj.id(), name.c_str()) > 0) H5Adelete(obj.id(), name.c_str());
        break;
      }
      case 5: {  // replace a dataset's content (maybe type and shape), or create one under a group
        if (path == "/") break;
        std::vector<hsize_t> dims;
        std::string at = path;
        if (!is_group) {
          dims = h5::dset_info(h5::Loc{h5::Handle(H5Oopen(f.id(), parent_of(path).c_str(), H5P_DEFAULT)), f.file,
                                       parent_of(path)}, leaf_of(path)).dims;
          H5Ldelete(f.id(), path.c_str(), H5P_DEFAULT);
        } else {
          at = path + "/" + name;
          if (H5Lexists(f.id(), at.c_str(), H5P_DEFAULT) > 0) break;
        }
        const h5::Loc parent{h5::Handle(H5Oopen(f.id(), parent_of(at).c_str(), H5P_DEFAULT)), f.file, parent_of(at)};
        write_dataset(parent, leaf_of(at), b, dims);
        break;
      }
      case 6:  // delete the link
        if (path != "/") H5Ldelete(f.id(), path.c_str(), H5P_DEFAULT);
        break;
      case 7: {  // rename it (same group), or add an empty group under a group
        if (path != "/" && !(b.u8() & 1)) {
          const std::string to = parent_of(path) + (parent_of(path) == "/" ? "" : "/") + name;
          if (H5Lexists(f.id(), to.c_str(), H5P_DEFAULT) <= 0) H5Lmove(f.id(), path.c_str(), f.id(), to.c_str(), H5P_DEFAULT, H5P_DEFAULT);
        } else if (is_group) {
          const std::string to = (path == "/" ? "" : path) + "/" + name;
          if (H5Lexists(f.id(), to.c_str(), H5P_DEFAULT) <= 0) h5::group_create(obj, name);
        }
        break;
      }
    }
  }
}

}  // namespace fuzz_edit

// Writes the edited, sealed input file for data (first byte: which base) and returns its path.
inline const std::string& fuzz_hdf5_edited_input(const uint8_t* data, size_t size, const char* corpus_dir) {
  const auto& all = fuzz_edit::bases(corpus_dir);
  fuzz_edit::Bytes b{data, size};
  const fuzz_edit::Base& base = all[b.u8() % all.size()];
  const std::string& path = fuzz_write_input(reinterpret_cast<const uint8_t*>(base.bytes.data()), base.bytes.size(), ".h5");
  try {
    // the base is a valid jwm file this process loaded: libhdf5 directly (jwm's checked open would digest it
    // and look at it once more for nothing); file_seal below rewrites the seal record
    const h5::Loc f{h5::Handle(H5Fopen(path.c_str(), H5F_ACC_RDWR, H5P_DEFAULT)), path, "/"};
    if (!f.h.valid()) std::abort();  // the harness is broken, not a finding
    fuzz_edit::apply(f, base, b);
  } catch (const Error&) {
    // an edit the helpers refuse (e.g. an attribute name HDF5 rejects) ends the edits; the file stays valid HDF5
  }
  h5::file_seal(path);
  return path;
}

}  // namespace jwm
