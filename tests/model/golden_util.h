// golden_util.h — comparing jwm tensors against PyTorch golden files (tests only).
#pragma once
#include <gtest/gtest.h>

#include <cmath>
#include <string>
#include <vector>

#include "model/safetensors.h"

namespace jwm::test {

inline std::string golden_path(const std::string& name) {
  const char* s = std::getenv("JWM_SOURCE_DIR");
  return std::string(s ? s : JWM_SOURCE_DIR) + "/tests/golden/" + name;
}

inline std::vector<int64_t> golden_shape(const SafetensorsFile& f, const std::string& name) {
  const StTensor* t = f.find(name);
  if (!t) ADD_FAILURE() << f.path() << ": missing tensor " << name;
  return t ? t->shape : std::vector<int64_t>{};
}

inline std::vector<double> golden_read(const SafetensorsFile& f, const std::string& name) {
  auto shape = golden_shape(f, name);
  int64_t n = 1;
  for (auto s : shape) n *= s;
  std::vector<double> v(static_cast<std::size_t>(n));
  f.read_f64(name, v.data(), shape);
  return v;
}

// Relative L2 error ||a − ref|| / ||ref|| ≤ rtol (the oneDNN compare_vectors style: matmul-heavy outputs
// have errors proportional to the tensor's norm, not per element). Reports max |diff| and the first offenders.
template <class T>
double golden_expect_close(const std::string& what, const T* a, const std::vector<double>& ref, double rtol) {
  double num = 0, den = 0, maxd = 0;
  for (std::size_t i = 0; i < ref.size(); ++i) {
    const double d = double(a[i]) - ref[i];
    num += d * d;
    den += ref[i] * ref[i];
    maxd = std::max(maxd, std::fabs(d));
  }
  const double rel = std::sqrt(num) / std::max(std::sqrt(den), 1e-30);
  EXPECT_LE(rel, rtol) << what << ": relative L2 error " << rel << " (max |diff| " << maxd << ", n=" << ref.size()
                       << ")";
  return rel;
}

}  // namespace jwm::test
