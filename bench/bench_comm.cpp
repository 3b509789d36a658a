// bench_comm.cpp — `mpirun -n P jwm bench comm [--sizes B,...] [--json]`: point-to-point ping-pong between rank 0
// and every other rank in turn, one message size at a time: latency (half the round trip) and achieved rate
// (bytes / half round trip), medians over the repetitions. Each row names both ranks' hosts, so on a cluster the
// figures are per link (docs/training.md, "Across nodes"; tests/cluster/netns_cluster.sh shapes the links).
//
// The ranks not in the current pair wait on an ibarrier without spinning (comm_wait_idle): on shared cores a
// spinning bystander would slow the pair it waits for. Repetitions per size: enough for ~64 MiB moved each way
// (at least 5, at most --iters), after 2 untimed warm-up round trips (connection setup, first-touch pages).
#include <CLI/CLI.hpp>
#include <fmt/format.h>
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <sstream>

#include "base/check.h"
#include "base/clock.h"
#include "base/cli_checks.h"
#include "bench/cli.h"
#include "comm/comm.h"

namespace jwm {
namespace {

constexpr int kTagPing = 7101, kTagPong = 7102;

// "8,64K,1M" -> bytes; K/M are binary. Every size must lie in [1, 1 GiB].
std::vector<int64_t> bench_comm_parse_sizes(const std::string& s) {
  std::vector<int64_t> out;
  std::stringstream ss(s);
  std::string tok;
  while (std::getline(ss, tok, ',')) {
    int64_t mult = 1;
    std::string num = tok;
    if (!num.empty() && (num.back() == 'K' || num.back() == 'M')) {
      mult = num.back() == 'K' ? 1024 : 1024 * 1024;
      num.pop_back();
    }
    const auto v = cli_parse_int(num);
    JWM_CHECK(v && *v >= 1 && *v * mult <= (int64_t(1) << 30),
              "bench comm --sizes '{}': size '{}': expected a byte count in [1, 1G] (suffix K or M allowed)", s, tok);
    out.push_back(*v * mult);
  }
  JWM_CHECK(!out.empty(), "bench comm --sizes '{}': expected at least one size", s);
  return out;
}

void bench_comm_run(const std::string& sizes_s, int max_iters, bool json) {
  const std::vector<int64_t> sizes = bench_comm_parse_sizes(sizes_s);
  MpiSession session(nullptr, nullptr);
  Comm comm;
  JWM_CHECK(comm.size() >= 2, "bench comm: {} rank: expected at least 2 (mpirun -n 2 or more)", comm.size());
  char host[256] = {};
  gethostname(host, sizeof host - 1);
  const std::vector<std::string> hosts = comm.allgather(host);
  std::vector<char> buf(std::size_t(*std::max_element(sizes.begin(), sizes.end())));
  if (comm.is_root() && !json)
    std::printf("%-24s %-24s %10s %8s %12s %12s\n", "rank 0 host", "peer host", "peer rank", "bytes", "latency_us",
                "rate_gbit_s");
  for (int peer = 1; peer < comm.size(); ++peer) {
    for (const int64_t bytes : sizes) {
      const int iters = int(std::clamp<int64_t>((int64_t(64) << 20) / bytes, 5, max_iters));
      std::vector<double> half;
      if (comm.rank() == 0 || comm.rank() == peer) {
        const int other = comm.rank() == 0 ? peer : 0;
        for (int it = 0; it < iters + 2; ++it) {
          const double t0 = now_s();
          if (comm.rank() == 0) {
            comm.send(buf.data(), std::size_t(bytes), other, kTagPing);
            comm.recv(buf.data(), std::size_t(bytes), other, kTagPong);
          } else {
            comm.recv(buf.data(), std::size_t(bytes), other, kTagPing);
            comm.send(buf.data(), std::size_t(bytes), other, kTagPong);
          }
          if (it >= 2) half.push_back((now_s() - t0) / 2);
        }
      }
      Comm::Request r = comm.ibarrier();
      comm_wait_idle(comm, r, 1);
      if (!comm.is_root()) continue;
      std::sort(half.begin(), half.end());
      const double t = half[half.size() / 2];
      const double gbit = 8.0 * double(bytes) / t / 1e9;
      if (json) {
        nlohmann::json j{{"host", hosts[0]}, {"peer_host", hosts[std::size_t(peer)]}, {"peer_rank", peer},
                         {"bytes", bytes},   {"latency_us", 1e6 * t},                 {"rate_gbit_s", gbit},
                         {"iters", iters}};
        std::printf("%s\n", j.dump().c_str());
      } else {
        std::printf("%-24s %-24s %10d %8lld %12.1f %12.3f\n", hosts[0].c_str(), hosts[std::size_t(peer)].c_str(), peer,
                    static_cast<long long>(bytes), 1e6 * t, gbit);
      }
      std::fflush(stdout);
    }
  }
}

}  // namespace

void bench_comm_register(CLI::App& bench) {
  auto sizes = std::make_shared<std::string>("8,64K,1M,8M");
  auto iters = std::make_shared<int>(200);
  auto json = std::make_shared<bool>(false);
  CLI::App* c = bench.add_subcommand("comm", "Ping-pong latency and rate between rank 0 and every other rank (run under mpirun)");
  c->add_option("--sizes", *sizes, "message sizes in bytes, comma-separated (K, M suffixes)")->capture_default_str();
  c->add_option("--iters", *iters, "most timed round trips per size")->capture_default_str()->check(cli_int_in(5, 1000000));
  c->add_flag("--json", *json, "one JSON object per (peer, size) on stdout");
  c->callback([sizes, iters, json] { bench_comm_run(*sizes, *iters, *json); });
}

}  // namespace jwm
