// bench_encoder.cpp — `jwm bench encoder` (registered once it exists).
#include "tools/cli.h"
namespace jwm {
void bench_encoder_register(CLI::App&) {}
}  // namespace jwm
