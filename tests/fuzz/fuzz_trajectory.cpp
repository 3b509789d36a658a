// fuzz_trajectory.cpp — libFuzzer harness: a trajectory dataset (data/trajectory.h) edited by the fuzz bytes — keys,
// attributes, shapes, element types and values of a valid sealed jwm file changed with libhdf5
// (tests/fuzz/fuzz_hdf5_edit.h) — read in-process, no fork: TrajectoryReader and the first episodes in full
// (frames, actions, proprio, state). Arbitrary bytes as the file: fuzz_trajectory_file.cpp.
#include <algorithm>
#include <cstdint>

#include "data/trajectory.h"
#include "tests/fuzz/fuzz_hdf5_edit.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string& path = jwm::fuzz_hdf5_edited_input(data, size, "trajectory_file");
  jwm::fuzz_expect_clean_failure([&] {
    jwm::TrajectoryReader r(path);
    for (int64_t i = 0; i < std::min<int64_t>(r.n_episodes(), 4); ++i) {
      const jwm::Episode ep = r.read_episode(i);
      (void)jwm::trajectory_episode_digest(ep);
    }
  });
  return 0;
}
