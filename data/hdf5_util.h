// hdf5_util.h — RAII handles and checked helpers over the HDF5 C API (serial HDF5 only).
// defines: h5::Handle, h5::Loc, h5::Dtype, h5 file/group/attribute/dataset helpers
//
// Every failure throws jwm::Error with one line naming the file, the key (HDF5 path) and what was
// expected, so a bad dataset surfaces as e.g.
//   "traj.h5: key /episodes/000003/actions: expected float32, got uint8".
// HDF5's own error-stack printing is switched off (it prints pages to stderr); we report instead.
#pragma once
#include <hdf5.h>

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

namespace jwm::h5 {

// Owns one hid_t and closes it with the matching H5*close (chosen from H5Iget_type).
class Handle {
 public:
  Handle() = default;
  explicit Handle(hid_t id) : id_(id) {}
  ~Handle() { reset(); }
  Handle(Handle&& o) noexcept : id_(o.id_) { o.id_ = -1; }
  Handle& operator=(Handle&& o) noexcept {
    if (this != &o) {
      reset();
      id_ = o.id_;
      o.id_ = -1;
    }
    return *this;
  }
  Handle(const Handle&) = delete;
  Handle& operator=(const Handle&) = delete;
  hid_t get() const { return id_; }
  bool valid() const { return id_ >= 0; }
  void reset();

 private:
  hid_t id_ = -1;
};

// An open file or group plus the names used in error messages.
struct Loc {
  Handle h;
  std::string file;  // path of the HDF5 file
  std::string key;   // HDF5 path of this object ("/" for the root)
  hid_t id() const { return h.get(); }
  std::string child_key(const std::string& name) const;
};

// Element types we store. f16 is IEEE binary16 (h5py reads it as float16); bf16 is stored as uint16
// bit patterns (HDF5 1.10 and numpy have no bfloat16) and flagged by an attribute on the dataset.
enum class Dtype { u8, u16, i32, i64, f16, f32, f64 };
const char* dtype_name(Dtype d);
std::size_t dtype_size(Dtype d);

void silence_errors();  // idempotent; called by every opener below

// Files jwm creates start with a 512-byte user block that HDF5 skips. When a file is finished, file_seal
// writes into it a digest of every byte after it (base/digest64.h). file_open never hands a damaged file to
// libhdf5, which can crash on damaged metadata (1.10.8: SEGV in H5Dread, heap overflow under H5Aexists;
// tests/fuzz/known-hdf5):
//   sealed file    → the digest is checked first (a full read at memory speed); a mismatch is one line,
//                    naming the first damaged object when a probe finds one;
//   unsealed file  → (written before the seal, by h5py, or a .partial) a probe walks it in a forked child
//                    first — every group, attribute and dataset read whole — and a crash there is one line
//                    in the parent ("damaged metadata"), not a crash of jwm. A probe that runs longer than
//                    JWM_H5_PROBE_SECONDS (default 60) plus 1 s per 16 MB (libhdf5 can loop on damaged
//                    metadata) is killed and the file refused the same way.
// Opening a sealed file writable removes the seal (the file is about to change).
Loc file_create(const std::string& path);                  // truncates
Loc file_open(const std::string& path, bool writable);     // fails naming the file if not HDF5
// Seals the closed file `path` (made by file_create); every handle to it must be closed.
void file_seal(const std::string& path);
// True if `path` carries a seal (valid or not); for tests and `jwm` diagnostics.
bool file_is_sealed(const std::string& path);
// The digest a valid seal records (of every byte after the user block; file_open checks it), or nullopt for an
// unsealed file: a content identity that costs one 32-byte read (trainer/run_dir.h, the run's cache identity).
std::optional<uint64_t> file_seal_digest(const std::string& path);
void file_flush(const Loc& f);

bool exists(const Loc& loc, const std::string& name);      // direct child link
Loc group_create(const Loc& parent, const std::string& name);
Loc group_open(const Loc& parent, const std::string& name);  // fails naming the key if missing
std::vector<std::string> group_children(const Loc& g);       // link names, sorted by name

// Attributes on a file/group (attr_* on the Loc) or on a dataset by name (dset_attr_*).
bool attr_exists(const Loc& loc, const std::string& name);
void attr_write_str(const Loc& loc, const std::string& name, const std::string& v);
void attr_write_i64(const Loc& loc, const std::string& name, int64_t v);
void attr_write_f64(const Loc& loc, const std::string& name, double v);
void attr_write_f32_vec(const Loc& loc, const std::string& name, const std::vector<float>& v);
std::string attr_read_str(const Loc& loc, const std::string& name);
int64_t attr_read_i64(const Loc& loc, const std::string& name);
// A size attribute, checked before it is narrowed to int: 0 <= v < 2^24, else an error naming file and key (a
// negative size would match any shape in dset_expect and then size a vector by T·(−1)).
int attr_read_dim(const Loc& loc, const std::string& name, const std::string& path);
double attr_read_f64(const Loc& loc, const std::string& name);
std::vector<float> attr_read_f32_vec(const Loc& loc, const std::string& name, std::size_t expect_n);

struct DsetSpec {
  Dtype dtype = Dtype::f32;
  std::vector<hsize_t> dims;
  std::vector<hsize_t> chunk;  // empty: contiguous
  int deflate = 0;             // 0..9, needs chunk
  // Chunked datasets always carry HDF5's Fletcher-32 checksum (after deflate), verified by every read.
};
// Creates and writes a whole dataset from data (layout = dims, C order, element type = spec.dtype).
void dset_write(const Loc& parent, const std::string& name, const DsetSpec& spec, const void* data);

// An open dataset written a block of rows at a time (for data too large to hold whole).
class DsetWriter {
 public:
  DsetWriter(const Loc& parent, const std::string& name, const DsetSpec& spec);
  // Writes rows [row0, row0 + n) from data (C order, n · row elements of spec.dtype).
  void write_rows(int64_t row0, int64_t n, const void* data);

 private:
  Handle d_;
  std::string file_, key_;
  DsetSpec spec_;
};

struct DsetInfo {
  Dtype dtype;
  std::vector<hsize_t> dims;
  bool chunked = false;
  bool checksum = false;  // has the Fletcher-32 filter (files jwm wrote before it added them do not)
};
// Number of links (children) of a group.
int64_t group_count(const Loc& g);
// Shape/type of an existing dataset; fails naming the key if missing or of an unsupported type.
DsetInfo dset_info(const Loc& parent, const std::string& name);
// Checks dtype and rank, and each dims[i] against expect[i] unless expect[i] < 0; returns the dims.
std::vector<hsize_t> dset_expect(const Loc& parent, const std::string& name, Dtype dtype,
                                 const std::vector<int64_t>& expect);
// Reads the whole dataset into out (must hold prod(dims) elements of dtype's size), no conversion.
void dset_read(const Loc& parent, const std::string& name, Dtype dtype, void* out);
// Reads rows[i] (indices along dim 0) into out, row_elems elements each, no conversion.
void dset_read_rows(const Loc& parent, const std::string& name, Dtype dtype, const std::vector<int64_t>& rows,
                    void* out);
// Copies a group/dataset with its attributes (H5Ocopy: raw chunks, no recompression) to dst/dst_name.
void object_copy(const Loc& src, const std::string& src_name, const Loc& dst, const std::string& dst_name);
// Reads raw storage bytes of the dataset as it would appear in memory (dims + type), for comparisons.
std::vector<uint8_t> dset_read_bytes(const Loc& parent, const std::string& name);

}  // namespace jwm::h5
