// safetensors.h — read and write the safetensors tensor-file format (huggingface/safetensors).
// defines: jwm::StTensor, jwm::SafetensorsFile, jwm::StWrite, jwm::safetensors_write, st_dtype_size
// (F16/BF16 elements convert through base/half.h)
//
// Layout: u64 little-endian header size N, N bytes of JSON object (space padded), then the byte buffer.
// Each JSON entry is "name": {"dtype", "shape", "data_offsets": [BEGIN, END]} relative to the buffer;
// "__metadata__" is an optional string→string map. The reader validates the whole header at open
// (bounds, byte counts, no holes/overlaps, no duplicate keys) so later accesses need no checks: a bad
// file is a one-line jwm::Error naming the file and the problem, never a crash or an out-of-bounds read.
#pragma once
#include <cstdint>
#include <map>
#include <string>
#include <vector>

namespace jwm {

struct StTensor {
  std::string name;
  std::string dtype;  // "F32", "F16", "BF16", "F64", "I64", "I32", "I16", "I8", "U8", "BOOL", ...
  std::vector<int64_t> shape;
  int64_t offset = 0, nbytes = 0;  // into the data buffer (after the header)
};

// Bytes per element of a safetensors dtype string; 0 if the dtype is unknown.
int64_t st_dtype_size(const std::string& dtype);
// "[2, 3, 4]" — for error messages.
std::string st_shape_str(const std::vector<int64_t>& shape);

class SafetensorsFile {  // maps the whole file read-only; validates everything at open
 public:
  explicit SafetensorsFile(const std::string& path);
  ~SafetensorsFile();
  SafetensorsFile(const SafetensorsFile&) = delete;
  SafetensorsFile& operator=(const SafetensorsFile&) = delete;

  const std::vector<StTensor>& tensors() const { return tensors_; }  // in data-offset order
  const StTensor* find(const std::string& name) const;                // null if absent
  const std::map<std::string, std::string>& metadata() const { return metadata_; }
  const uint8_t* data(const StTensor& t) const { return buffer_ + t.offset; }
  // Copies tensor `name` into dst converting F32/F16/BF16/F64 → float. Fails (naming file, tensor and
  // both shapes) if the tensor is missing, has another dtype, or its shape differs from `expect`.
  void read_f32(const std::string& name, float* dst, const std::vector<int64_t>& expect) const;
  void read_f64(const std::string& name, double* dst, const std::vector<int64_t>& expect) const;
  const std::string& path() const { return path_; }

 private:
  const StTensor& checked(const std::string& name, const std::vector<int64_t>& expect) const;

  std::string path_;
  const uint8_t* map_ = nullptr;  // whole file
  int64_t map_size_ = 0;
  const uint8_t* buffer_ = nullptr;  // map_ + 8 + header size
  std::vector<StTensor> tensors_;
  std::map<std::string, size_t> index_;  // name → position in tensors_
  std::map<std::string, std::string> metadata_;
};

struct StWrite {
  std::string name;
  std::string dtype;
  std::vector<int64_t> shape;
  const void* data;
  int64_t nbytes;  // must equal numel · st_dtype_size(dtype)
};
// Writes atomically (path.partial, fsync, rename: base/file_atomic.h), header padded with spaces to 8 bytes, tensors in the
// given order. Fails on duplicate names, unknown dtype or a byte count that does not match the shape.
void safetensors_write(const std::string& path, const std::vector<StWrite>& tensors,
                       const std::map<std::string, std::string>& metadata = {});

}  // namespace jwm
