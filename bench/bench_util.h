// bench_util.h — pieces shared by the bench cases (defined in bench_predictor.cpp).
// defines: bench_paper_config, bench_cpu_config
#pragma once
#include <string>

#include "model/config.h"

namespace jwm {

// The paper's Wall JEPA-WM predictor (16×16 tokens, D = 400, depth 6) with the given variant.
PredictorConfig bench_paper_config(const std::string& variant);
// CPU-scale default: the built-in pyramid encoder's features (8×8 tokens, width 12) and a 256-wide predictor.
PredictorConfig bench_cpu_config(const std::string& variant);

}  // namespace jwm
