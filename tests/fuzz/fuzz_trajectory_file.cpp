// fuzz_trajectory_file.cpp — libFuzzer harness: arbitrary bytes as a trajectory dataset file (data/trajectory.h,
// HDF5), through the seal check and the forked probe of h5::file_open (~100 ms per input under ASan; CI replays
// its corpus and regressions once, the in-process harness fuzz_trajectory.cpp does the fuzzing).
// Opens it with TrajectoryReader and reads the first episodes in full (frames, actions, proprio, state).
#include <algorithm>
#include <cstdint>

#include "data/trajectory.h"
#include "tests/fuzz/fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string& path = jwm::fuzz_write_input(data, size, ".h5");
  jwm::fuzz_expect_clean_failure([&] {
    jwm::TrajectoryReader r(path);
    for (int64_t i = 0; i < std::min<int64_t>(r.n_episodes(), 4); ++i) {
      const jwm::Episode ep = r.read_episode(i);
      (void)jwm::trajectory_episode_digest(ep);
    }
  });
  return 0;
}
