// pusht.cpp — placeholder until the pusht environment lands (owned by the environments work).
#include "eval/datagen.h"
#include "model/check.h"
namespace jwm {
std::unique_ptr<Env> env_make_pusht() { JWM_FAIL("environment 'pusht' is not implemented yet"); }
std::unique_ptr<DataPolicy> datagen_policy_pusht(const DatagenOptions&) { JWM_FAIL("environment 'pusht' is not implemented yet"); }
}  // namespace jwm
