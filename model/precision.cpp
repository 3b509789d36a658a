// precision.cpp — the names of Precision (model/matmul.h), apart from the oneDNN code so that config parsers
// (fuzzed alone, tests/fuzz) link without oneDNN.
#include "base/check.h"
#include "model/matmul.h"

namespace jwm {

Precision precision_parse(const std::string& s) {
  if (s == "fp32") return Precision::fp32;
  if (s == "bf16") return Precision::bf16;
  JWM_FAIL("precision '{}': expected fp32 or bf16", s);
}
const char* precision_name(Precision p) { return p == Precision::fp32 ? "fp32" : "bf16"; }

}  // namespace jwm
