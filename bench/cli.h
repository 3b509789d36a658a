// cli.h — the bench library's subcommands, registered by the jwm executable (tools/jwm.cpp).
// defines: bench_register_cli
//
// jwm bench {predictor,encoder,loader,envs,train,planner,comm}.
// Callbacks run inside CLI11's parse(), so main()'s handler turns their errors into one line.
#pragma once

namespace CLI {
class App;
}

namespace jwm {
void bench_register_cli(CLI::App& app);  // adds `jwm bench` and every case below as its sub-subcommand

// Each bench/bench_<case>.cpp registers its case under `jwm bench`.
void bench_predictor_register(CLI::App& bench);
void bench_encoder_register(CLI::App& bench);
void bench_loader_register(CLI::App& bench);
void bench_envs_register(CLI::App& bench);
void bench_train_register(CLI::App& bench);
void bench_planner_register(CLI::App& bench);  // bench_planner.cpp: the CEM unroll vs GEMM peak and PyTorch
void bench_comm_register(CLI::App& bench);     // bench_comm.cpp: ping-pong latency and rate per rank pair
}  // namespace jwm
