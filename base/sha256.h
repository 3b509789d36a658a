// sha256.h — SHA-256 (FIPS 180-4): identities of weight files and datasets (encoder identity, cache source hash).
// defines: Sha256, sha256_hex, sha256_file_hex
// Plain and self-contained: model/ links no crypto library, and these hashes name data, they guard nothing.
#pragma once
#include <array>
#include <cstddef>
#include <cstdint>
#include <string>

namespace jwm {

class Sha256 {
 public:
  Sha256();
  void update(const void* data, std::size_t n);
  std::array<uint8_t, 32> digest();  // finishes the hash; the object is spent afterwards

 private:
  void block(const uint8_t* p);
  std::array<uint32_t, 8> h_;
  uint8_t buf_[64];
  std::size_t fill_ = 0;
  uint64_t total_ = 0;
};

std::string sha256_hex(const std::array<uint8_t, 32>& d);
// Hex SHA-256 of a file's bytes; throws naming the file if it cannot be read.
std::string sha256_file_hex(const std::string& path);

}  // namespace jwm
