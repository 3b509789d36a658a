// digest64.h — a fast 64-bit content digest (four independent multiply–rotate lanes, ~memory speed): the seal
// of the HDF5 files jwm writes (data/hdf5_util.h file_seal), where SHA-256 would cost seconds per GB at open.
// defines: Digest64, digest64_file_range
// It detects damage (flipped bits, torn writes, changed bytes); it is no defence against a forger.
#pragma once
#include <cstddef>
#include <cstdint>
#include <string>

namespace jwm {

class Digest64 {
 public:
  explicit Digest64(uint64_t seed = 0);
  void update(const void* data, std::size_t n);
  uint64_t digest() const;  // of everything given so far; update may continue afterwards

 private:
  void stripe(const unsigned char* p);  // 32 bytes, one word per lane
  uint64_t v_[4];
  unsigned char buf_[32];
  std::size_t fill_ = 0;
  uint64_t total_ = 0;
};

// Digest64 of the bytes [begin, end) of the file at `path`; throws naming the file if it cannot be read whole.
uint64_t digest64_file_range(const std::string& path, uint64_t begin, uint64_t end);

}  // namespace jwm
