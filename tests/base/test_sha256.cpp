// test_sha256.cpp — FIPS 180-2 known answers, chunking independence and the file helper.
#include <gtest/gtest.h>

#include <cstdio>
#include <string>

#include "base/check.h"
#include "base/sha256.h"

using namespace jwm;

static std::string sha(const std::string& s, std::size_t chunk) {
  Sha256 h;
  for (std::size_t i = 0; i < s.size(); i += chunk) h.update(s.data() + i, std::min(chunk, s.size() - i));
  return sha256_hex(h.digest());
}

TEST(Sha256, KnownAnswers) {
  EXPECT_EQ(sha("", 1), "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
  EXPECT_EQ(sha("abc", 1), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  const std::string two = "abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq";  // 448 bits: padding spills a block
  for (std::size_t chunk : {1, 7, 63, 64, 1000})
    EXPECT_EQ(sha(two, chunk), "248d6a61d20638b8e5c026930c3e6039a33ce45964ff2167f6ecedd419db06c1") << chunk;
  EXPECT_EQ(sha(std::string(1000000, 'a'), 4096), "cdc76e5c9914fb9281a1c7e284d73e67f1809a48a497200e046d39ccc7112cd0");
}

TEST(Sha256, FileHelper) {
  const std::string p = ::testing::TempDir() + "/sha_abc.bin";
  std::FILE* f = std::fopen(p.c_str(), "wb");
  std::fputs("abc", f);
  std::fclose(f);
  EXPECT_EQ(sha256_file_hex(p), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  std::remove(p.c_str());
  EXPECT_THROW(sha256_file_hex(p), Error);
}
