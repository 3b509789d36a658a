// test_check.cpp — jwm::Error messages are one line whatever bytes of input they quote (found by tests/fuzz:
// YAML parse errors quoting a line break, CSV cells with CR, section names with NUL bytes).
#include <gtest/gtest.h>

#include <string>

#include "base/check.h"

namespace jwm {
namespace {

std::string message_of(const std::string& quoted) {
  try {
    JWM_FAIL("key '{}': expected a number", quoted);
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

TEST(Check, MessagesQuotingControlBytesStayOneLine) {
  const std::string m = message_of(std::string("a\nb\rc\td\0e\x7f" "f", 11));
  EXPECT_EQ(m.find('\n'), std::string::npos) << m;
  EXPECT_EQ(m.find('\r'), std::string::npos) << m;
  for (const char c : m) EXPECT_TRUE(static_cast<unsigned char>(c) >= 0x20 && c != 0x7f) << m;
  EXPECT_NE(m.find("key 'a\\nb\\rc\\td\\x00e\\x7ff': expected a number"), std::string::npos) << m;
}

TEST(Check, PrintableAndUtf8TextIsKept) {
  const std::string m = message_of("W+1 = 4, α ≥ 0, path/with spaces.yaml");
  EXPECT_NE(m.find("key 'W+1 = 4, α ≥ 0, path/with spaces.yaml': expected a number"), std::string::npos) << m;
}

}  // namespace
}  // namespace jwm
