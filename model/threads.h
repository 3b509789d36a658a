// threads.h — OpenMP threads per MPI rank: the layout ranks × threads that fills a node's cores without
// oversubscribing them.
// defines: ThreadLayout, threads_per_rank_apply
//
// Note [Threads per rank]: OpenMP starts as many threads as the process's affinity mask has CPUs. mpirun binds
// each rank to one core when there are no more ranks than cores (1 thread each), but with --oversubscribe (the
// demo's training ranks plus an evaluation rank on 2 cores) it binds nothing, and every rank started one thread per
// core of the node: 3 ranks x 2 threads on 2 cores, each parallel region waiting for a descheduled thread. So,
// unless OMP_NUM_THREADS is set, a rank runs max(1, cpus in its mask / ranks on its node) threads. The layout
// 2 ranks x 1 thread is also what measures fastest at the cpu configs (docs/performance.md "CPU-scale configs").
// Thread count changes the order of a few reductions (bias and norm gradients); a run's numbers are reproducible
// for the same layout.
#pragma once
namespace jwm {

struct ThreadLayout {
  int threads = 1;         // OpenMP threads of this rank
  int node_ranks = 1;      // ranks on this rank's node
  int cpus = 1;            // CPUs in this rank's affinity mask
  bool from_env = false;   // OMP_NUM_THREADS was set: left as the user chose
};

// Sets omp_set_num_threads per Note [Threads per rank] (unless OMP_NUM_THREADS is set) and returns the layout.
ThreadLayout threads_per_rank_apply(int node_ranks);

}  // namespace jwm
