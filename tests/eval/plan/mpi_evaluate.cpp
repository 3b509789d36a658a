// mpi_evaluate.cpp — run under `mpirun -n 2`: eval_run's error agreement (Note [Error agreement]). A world model
// that fails on the last rank only, inside its first episode: every rank throws (the others "rank r: …"), none
// hangs, the others stop after their current episode instead of running the rest; resuming the same directory
// with a working model completes exactly the missing episodes, and the table equals an uninterrupted run's.
#include <cstdio>
#include <filesystem>

#include "comm/comm.h"
#include "eval/plan/evaluate.h"
#include "eval/plan/oracle_model.h"
#include "eval/plan/plan_cli.h"
#include "model/encoder_pyramid.h"

using namespace jwm;

namespace {

// The oracle, failing at its first unroll on one rank.
class FailingModel : public WorldModel {
 public:
  FailingModel(std::unique_ptr<WorldModel> m, bool fail) : m_(std::move(m)), fail_(fail) {}
  WmDims dims() const override { return m_->dims(); }
  std::string describe() const override { return m_->describe(); }
  WmFrame encode(const uint8_t* rgb, int h, int w, std::span<const double> q) override { return m_->encode(rgb, h, w, q); }
  void observe_state(std::span<const double> s) override { m_->observe_state(s); }
  void unroll(const WmFrame& ctx, const float* a, int64_t S, int64_t L, bool last_only, float* vis, float* prop) override {
    JWM_CHECK(!fail_, "test: the model fails on this rank");
    m_->unroll(ctx, a, S, L, last_only, vis, prop);
  }

 private:
  std::unique_ptr<WorldModel> m_;
  bool fail_;
};

}  // namespace

int main(int argc, char** argv) {
  MpiSession mpi(&argc, &argv);
  Comm world;
  int failures = 0;
  auto check = [&](bool ok, const std::string& what) {
    if (!ok) std::fprintf(stderr, "FAIL rank %d: %s\n", world.rank(), what.c_str()), ++failures;
  };
  try {
    const auto dir = std::filesystem::temp_directory_path() / fmt::format("jwm_mpi_evaluate_{}", world.size());
    if (world.is_root()) std::filesystem::remove_all(dir);
    world.barrier();
    EvalConfig c = eval_config_defaults("wall");
    c.episodes = 12, c.planner.samples = 16, c.planner.elites = 4, c.planner.iterations = 2;
    const NormStats st = plan_reference_stats("wall");
    auto oracle = [&] { return oracle_model_make("wall", pyramid_encoder_make(PyramidConfig{}), st, c.frameskip, -1); };
    EvalRunOptions o;
    o.out_dir = (dir / "failed").string();
    {
      FailingModel wm(oracle(), world.rank() == world.size() - 1);
      o.model = wm.describe();
      std::string msg;
      try {
        eval_run(world, c, wm, st, o);
      } catch (const Error& e) {
        msg = e.what();
      }
      const bool mine = world.rank() == world.size() - 1;
      check(msg.find("test: the model fails on this rank") != std::string::npos &&
                (mine || msg.rfind(fmt::format("rank {}: ", world.size() - 1), 0) == 0),
            "expected the failing rank's message, got '" + msg + "'");
      const int64_t n = int64_t(eval_read_records(o.out_dir).size());
      // the healthy ranks stop after the episode they were running when the counter was pushed past the end
      check(n < c.episodes, fmt::format("{} of {} episodes recorded: the healthy ranks did not stop", n, c.episodes));
      if (world.is_root()) std::printf("failure on rank %d: every rank threw; %lld of %lld episodes recorded\n",
                                       world.size() - 1, (long long)n, (long long)c.episodes);
      check(!std::filesystem::exists(std::filesystem::path(o.out_dir) / "eval.csv"), "a failed evaluation wrote eval.csv");
    }
    {
      FailingModel wm(oracle(), false);
      const EvalSummary s = eval_run(world, c, wm, st, o);
      check(s.episodes == c.episodes, fmt::format("resumed: {} episodes", s.episodes));
      EvalRunOptions ref = o;
      ref.out_dir = (dir / "ref").string();
      const EvalSummary r = eval_run(world, c, wm, st, ref);
      const auto a = eval_read_records(o.out_dir), b = eval_read_records(ref.out_dir);
      check(a.size() == b.size(), "record counts differ");
      for (std::size_t i = 0; i < std::min(a.size(), b.size()); ++i)
        check(a[i].episode == b[i].episode && a[i].final_state == b[i].final_state && a[i].success == b[i].success,
              fmt::format("episode {} differs after the resume", i));
      check(r.success == s.success && r.end_dist == s.end_dist, "summary differs after the resume");
    }
    world.barrier();
    if (world.is_root()) std::filesystem::remove_all(dir);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "FAIL rank %d: %s\n", world.rank(), e.what());
    ++failures;
  }
  int64_t f = failures;
  world.allreduce_sum(&f, 1);
  if (world.is_root()) std::printf(f == 0 ? "PASS\n" : "FAILED\n");
  return f == 0 ? 0 : 1;
}
