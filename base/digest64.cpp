#include "base/digest64.h"

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <vector>

#include "base/check.h"
#include "base/file_identity.h"

namespace jwm {
namespace {

// Odd 64-bit constants with well-spread bits (the primes of the xxHash family: their mixing is well studied).
constexpr uint64_t P1 = 0x9E3779B185EBCA87ull, P2 = 0xC2B2AE3D27D4EB4Full, P3 = 0x165667B19E3779F9ull,
                   P4 = 0x85EBCA77C2B2AE63ull;

inline uint64_t rotl(uint64_t x, int r) { return (x << r) | (x >> (64 - r)); }
inline uint64_t load64(const unsigned char* p) {
  uint64_t w;
  std::memcpy(&w, p, 8);  // little-endian hosts only (x86-64, aarch64): the digest is stored, not exchanged
  return w;
}
inline uint64_t lane(uint64_t acc, uint64_t w) { return rotl(acc + w * P2, 31) * P1; }

}  // namespace

Digest64::Digest64(uint64_t seed) {
  v_[0] = seed + P1 + P2;
  v_[1] = seed + P2;
  v_[2] = seed;
  v_[3] = seed - P1;
}

void Digest64::stripe(const unsigned char* p) {
  v_[0] = lane(v_[0], load64(p));
  v_[1] = lane(v_[1], load64(p + 8));
  v_[2] = lane(v_[2], load64(p + 16));
  v_[3] = lane(v_[3], load64(p + 24));
}

void Digest64::update(const void* data, std::size_t n) {
  const auto* p = static_cast<const unsigned char*>(data);
  total_ += n;
  if (fill_ > 0) {
    const std::size_t take = std::min(n, sizeof buf_ - fill_);
    std::memcpy(buf_ + fill_, p, take);
    fill_ += take, p += take, n -= take;
    if (fill_ < sizeof buf_) return;
    stripe(buf_);
    fill_ = 0;
  }
  for (; n >= 32; p += 32, n -= 32) stripe(p);
  std::memcpy(buf_, p, n);
  fill_ = n;
}

uint64_t Digest64::digest() const {
  uint64_t h = rotl(v_[0], 1) + rotl(v_[1], 7) + rotl(v_[2], 12) + rotl(v_[3], 18);
  for (uint64_t v : v_) h = (h ^ lane(0, v)) * P1 + P4;
  h += total_;
  std::size_t i = 0;
  for (; i + 8 <= fill_; i += 8) h = rotl(h ^ lane(0, load64(buf_ + i)), 27) * P1 + P4;
  for (; i < fill_; ++i) h = rotl(h ^ (uint64_t(buf_[i]) * P3), 11) * P1;
  // final avalanche: every input bit reaches every output bit
  h ^= h >> 33, h *= P2, h ^= h >> 29, h *= P3, h ^= h >> 32;
  return h;
}

uint64_t digest64_file_range(const std::string& path, uint64_t begin, uint64_t end) {
  const int fd = file_open_read("digest of", path);  // a FIFO is refused, not waited on
  Digest64 d;
  // 4 MiB blocks, but no larger than the range: a small file must not pay for zeroing 4 MiB (3 digests per
  // sealed HDF5 input were most of the in-process fuzz harnesses' time under ASan)
  std::vector<unsigned char> buf(std::size_t(std::clamp<uint64_t>(end > begin ? end - begin : 0, 1, uint64_t(4) << 20)));
  uint64_t at = begin;
  while (at < end) {
    const std::size_t want = static_cast<std::size_t>(std::min<uint64_t>(buf.size(), end - at));
    const ssize_t got = ::pread(fd, buf.data(), want, static_cast<off_t>(at));
    if (got <= 0) {
      const int e = errno;
      ::close(fd);
      JWM_FAIL("{}: cannot read bytes {}..{}: {}", path, at, end, got == 0 ? "file ends early" : std::strerror(e));
    }
    d.update(buf.data(), static_cast<std::size_t>(got));
    at += static_cast<uint64_t>(got);
  }
  ::close(fd);
  return d.digest();
}

}  // namespace jwm
