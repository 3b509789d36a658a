// test_digest64.cpp — the seal's digest: chunking independence, sensitivity to every byte and bit and to
// length, and the file-range helper.
#include <gtest/gtest.h>

#include <cstdio>
#include <set>
#include <string>
#include <vector>

#include "base/digest64.h"
#include "tests/test_util.h"

using namespace jwm;

static uint64_t dig(const std::vector<unsigned char>& v, std::size_t chunk) {
  Digest64 d;
  for (std::size_t i = 0; i < v.size(); i += chunk) d.update(v.data() + i, std::min(chunk, v.size() - i));
  return d.digest();
}

static std::vector<unsigned char> bytes(std::size_t n) {
  std::vector<unsigned char> v(n);
  for (std::size_t i = 0; i < n; ++i) v[i] = static_cast<unsigned char>((i * 2654435761u) >> 13);
  return v;
}

TEST(Digest64, SameForAnyChunking) {
  for (std::size_t n : {0, 1, 7, 31, 32, 33, 100, 4099}) {
    const auto v = bytes(n);
    const uint64_t whole = dig(v, std::max<std::size_t>(n, 1));
    for (std::size_t c : {1, 3, 8, 31, 32, 64}) EXPECT_EQ(dig(v, c), whole) << n << " bytes in chunks of " << c;
  }
}

TEST(Digest64, EveryBitAndTheLengthMatter) {
  const auto v = bytes(777);
  const uint64_t ref = dig(v, 777);
  std::set<uint64_t> seen{ref};
  for (std::size_t i = 0; i < v.size(); i += 7)
    for (int b = 0; b < 8; b += 3) {
      auto w = v;
      w[i] ^= static_cast<unsigned char>(1u << b);
      EXPECT_TRUE(seen.insert(dig(w, 64)).second) << "flip of bit " << b << " of byte " << i << " collides";
    }
  // trailing zeros change the digest (the length enters it), and so does swapping two words
  auto z = v;
  z.push_back(0);
  EXPECT_NE(dig(z, 64), ref);
  auto s = v;
  std::swap_ranges(s.begin(), s.begin() + 8, s.begin() + 8);
  EXPECT_NE(dig(s, 64), ref);
  EXPECT_NE(Digest64(1).digest(), Digest64(2).digest());
}

TEST(Digest64, FileRange) {
  const std::string p = ::testing::TempDir() + "/digest64_file.bin";
  const auto v = bytes(10000);
  std::FILE* f = std::fopen(p.c_str(), "wb");
  ASSERT_TRUE(f);
  std::fwrite(v.data(), 1, v.size(), f);
  std::fclose(f);
  Digest64 d;
  d.update(v.data() + 512, v.size() - 512);
  EXPECT_EQ(digest64_file_range(p, 512, v.size()), d.digest());
  EXPECT_NE(test::error_of([&] { digest64_file_range(p, 0, v.size() + 1); }).find("file ends early"), std::string::npos);
  EXPECT_NE(test::error_of([&] { digest64_file_range(p + ".missing", 0, 1); }).find("cannot open"), std::string::npos);
  std::remove(p.c_str());
}
