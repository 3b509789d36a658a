// bench_predictor.cpp — `jwm bench predictor` (registered once it exists).
#include "tools/cli.h"
namespace jwm {
void bench_predictor_register(CLI::App&) {}
}  // namespace jwm
