// pointmaze.cpp — placeholder until the pointmaze environment lands (owned by the environments work).
#include "eval/datagen.h"
#include "model/check.h"
namespace jwm {
std::unique_ptr<Env> env_make_pointmaze() { JWM_FAIL("environment 'pointmaze' is not implemented yet"); }
std::unique_ptr<DataPolicy> datagen_policy_pointmaze(const DatagenOptions&) { JWM_FAIL("environment 'pointmaze' is not implemented yet"); }
}  // namespace jwm
