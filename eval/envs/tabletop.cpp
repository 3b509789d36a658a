// tabletop.cpp — placeholder until the tabletop environment lands (owned by the environments work).
#include "eval/datagen.h"
#include "model/check.h"
namespace jwm {
std::unique_ptr<Env> env_make_tabletop() { JWM_FAIL("environment 'tabletop' is not implemented yet"); }
std::unique_ptr<DataPolicy> datagen_policy_tabletop(const DatagenOptions&) { JWM_FAIL("environment 'tabletop' is not implemented yet"); }
}  // namespace jwm
