// wall.cpp — placeholder until the wall environment lands (owned by the environments work).
#include "eval/datagen.h"
#include "model/check.h"
namespace jwm {
std::unique_ptr<Env> env_make_wall() { JWM_FAIL("environment 'wall' is not implemented yet"); }
std::unique_ptr<DataPolicy> datagen_policy_wall(const DatagenOptions&) { JWM_FAIL("environment 'wall' is not implemented yet"); }
}  // namespace jwm
