// threads.cpp — threads_per_rank_apply (Note [Threads per rank]).
#include "model/threads.h"

#include <omp.h>
#include <sched.h>

#include <algorithm>
#include <cstdlib>

namespace jwm {

ThreadLayout threads_per_rank_apply(int node_ranks) {
  ThreadLayout l;
  l.node_ranks = std::max(1, node_ranks);
  cpu_set_t set;
  CPU_ZERO(&set);
  l.cpus = sched_getaffinity(0, sizeof(set), &set) == 0 ? std::max(1, CPU_COUNT(&set)) : omp_get_num_procs();
  const char* env = std::getenv("OMP_NUM_THREADS");
  l.from_env = env && *env;
  if (l.from_env) {
    l.threads = omp_get_max_threads();
  } else {
    l.threads = std::max(1, l.cpus / l.node_ranks);
    omp_set_num_threads(l.threads);
  }
  return l;
}

}  // namespace jwm
