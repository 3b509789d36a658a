// bench_loader.cpp — `jwm bench loader` (registered once it exists).
#include "tools/cli.h"
namespace jwm {
void bench_loader_register(CLI::App&) {}
}  // namespace jwm
