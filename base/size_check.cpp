// size_check.cpp — checked size arithmetic and the memory budget.
#include "base/size_check.h"

#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <cstdlib>

#include "base/check.h"

namespace jwm {

int64_t size_mul(int64_t a, int64_t b, const std::string& what) {
  JWM_CHECK(a >= 0 && b >= 0, "{}: negative size {} x {}", what, a, b);
  JWM_CHECK(a == 0 || b <= kSizeLimit / a, "{}: {} x {} exceeds 2^62 (sizes too large)", what, a, b);
  return a * b;
}

int64_t size_add(int64_t a, int64_t b, const std::string& what) {
  JWM_CHECK(a >= 0 && b >= 0, "{}: negative size {} + {}", what, a, b);
  JWM_CHECK(a <= kSizeLimit - b, "{}: {} + {} exceeds 2^62 (sizes too large)", what, a, b);
  return a + b;
}

namespace {
struct Budget {
  double bytes;
  std::string source;
};
Budget budget_read() {
  if (const char* e = std::getenv("JWM_MEMORY_BUDGET_MB")) {
    char* end = nullptr;
    errno = 0;
    const double mb = std::strtod(e, &end);
    JWM_CHECK(end != e && *end == '\0' && errno == 0 && std::isfinite(mb) && mb > 0,
              "JWM_MEMORY_BUDGET_MB = '{}': expected a positive number of MiB", e);
    return {mb * 1024 * 1024, "JWM_MEMORY_BUDGET_MB"};
  }
  const long pages = ::sysconf(_SC_PHYS_PAGES), page = ::sysconf(_SC_PAGESIZE);
  if (pages <= 0 || page <= 0) return {double(kSizeLimit), "no physical memory size known"};
  return {double(pages) * double(page), "this machine's physical memory"};
}
}  // namespace

double memory_budget_bytes() { return budget_read().bytes; }

void memory_check(double bytes, const std::string& what) {
  const Budget b = budget_read();
  JWM_CHECK(std::isfinite(bytes) && bytes <= b.bytes,
            "{}: needs {:.4g} bytes ({:.3g} GiB), more than the memory budget of {:.4g} bytes ({}; JWM_MEMORY_BUDGET_MB "
            "sets another)",
            what, bytes, bytes / double(1 << 30), b.bytes, b.source);
}

}  // namespace jwm
