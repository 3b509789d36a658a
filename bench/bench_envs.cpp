// bench_envs.cpp — `jwm bench envs` (registered once it exists).
#include "tools/cli.h"
namespace jwm {
void bench_envs_register(CLI::App&) {}
}  // namespace jwm
