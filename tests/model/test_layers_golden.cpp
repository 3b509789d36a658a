// test_layers_golden.cpp — each layer function against PyTorch (tests/golden/layers.safetensors, float64),
// in double (exact) and float (the production path, ≈1e-5 relative).
#include <nlohmann/json.hpp>

#include "model/layers.h"
#include "model/matmul.h"
#include "tests/model/golden_util.h"

using namespace jwm;
using namespace jwm::test;

namespace {

const SafetensorsFile& layers_file() {
  static SafetensorsFile f(golden_path("layers.safetensors"));
  return f;
}
nlohmann::json dims(const std::string& c) { return nlohmann::json::parse(layers_file().metadata().at("dims")).at(c); }

template <class T>
std::vector<T> rd(const std::string& n) {
  auto v = golden_read(layers_file(), n);
  return std::vector<T>(v.begin(), v.end());
}

template <class T>
void check_all(double tol) {
  const auto& f = layers_file();
  MatmulCtx mm;
  {  // linear
    auto d = dims("linear");
    const int64_t M = d["M"], I = d["I"], O = d["O"];
    auto x = rd<T>("linear.x"), w = rd<T>("linear.w"), b = rd<T>("linear.b"), dy = rd<T>("linear.dy");
    std::vector<T> y(M * O), dx(M * I, 0), dw(O * I, 0), db(O, 0);
    linear_forward(mm, y.data(), x.data(), w.data(), b.data(), M, I, O);
    linear_backward(mm, dx.data(), dw.data(), db.data(), dy.data(), x.data(), w.data(), M, I, O);
    golden_expect_close("linear.y", y.data(), golden_read(f, "linear.y"), tol);
    golden_expect_close("linear.dx", dx.data(), golden_read(f, "linear.dx"), tol);
    golden_expect_close("linear.dw", dw.data(), golden_read(f, "linear.dw"), tol);
    golden_expect_close("linear.db", db.data(), golden_read(f, "linear.db"), tol);
  }
  {  // layernorm
    auto d = dims("layernorm");
    const int64_t M = d["M"], C = d["C"];
    const double eps = d["eps"];
    auto x = rd<T>("layernorm.x"), w = rd<T>("layernorm.w"), b = rd<T>("layernorm.b"), dy = rd<T>("layernorm.dy");
    std::vector<T> y(M * C), mean(M), rstd(M), dx(M * C, 0), dw(C, 0), db(C, 0);
    layernorm_forward(y.data(), mean.data(), rstd.data(), x.data(), w.data(), b.data(), M, C, eps);
    layernorm_backward(dx.data(), dw.data(), db.data(), dy.data(), x.data(), w.data(), mean.data(), rstd.data(), M, C);
    golden_expect_close("layernorm.y", y.data(), golden_read(f, "layernorm.y"), tol);
    golden_expect_close("layernorm.dx", dx.data(), golden_read(f, "layernorm.dx"), tol);
    golden_expect_close("layernorm.dw", dw.data(), golden_read(f, "layernorm.dw"), tol);
    golden_expect_close("layernorm.db", db.data(), golden_read(f, "layernorm.db"), tol);
  }
  for (const char* act : {"gelu", "silu"}) {
    const std::string a = act;
    auto x = rd<T>(a + ".x"), dy = rd<T>(a + ".dy");
    std::vector<T> y(x.size()), dx(x.size(), 0);
    if (a == "gelu") {
      gelu_forward(y.data(), x.data(), int64_t(x.size()));
      gelu_backward(dx.data(), dy.data(), x.data(), int64_t(x.size()));
    } else {
      silu_forward(y.data(), x.data(), int64_t(x.size()));
      silu_backward(dx.data(), dy.data(), x.data(), int64_t(x.size()));
    }
    golden_expect_close(a + ".y", y.data(), golden_read(f, a + ".y"), tol);
    golden_expect_close(a + ".dx", dx.data(), golden_read(f, a + ".dx"), tol);
  }
  for (const char* cs : {"attention", "attention_full"}) {
    const std::string c = cs;
    const bool causal = c == "attention";  // "attention" is the frame-causal case
    auto d = dims(c);
    const int64_t B = d["B"], H = d["H"], T_ = d["T"], S = d["S"], Dh = d["Dh"], L = T_ * S;
    auto q = rd<T>(c + ".q"), k = rd<T>(c + ".k"), v = rd<T>(c + ".v"), dout = rd<T>(c + ".dout");
    std::vector<T> out(B * L * H * Dh), prob(attention_prob_size(B, H, T_, S, causal)),
        scr(attention_scratch_size(H, causal ? T_ : 1, causal ? S : L)), dq(q.size(), 0), dk(k.size(), 0), dv(v.size(), 0);
    attention_forward(mm, out.data(), prob.data(), q.data(), k.data(), v.data(), B, H, T_, S, Dh, causal, true);
    attention_backward(mm, dq.data(), dk.data(), dv.data(), scr.data(), dout.data(), prob.data(), q.data(), k.data(),
                       v.data(), B, H, T_, S, Dh, causal);
    golden_expect_close(c + ".out", out.data(), golden_read(f, c + ".out"), tol);
    golden_expect_close(c + ".dq", dq.data(), golden_read(f, c + ".dq"), tol);
    golden_expect_close(c + ".dk", dk.data(), golden_read(f, c + ".dk"), tol);
    golden_expect_close(c + ".dv", dv.data(), golden_read(f, c + ".dv"), tol);
  }
  {  // rope
    auto d = dims("rope");
    const int64_t B = d["B"], H = d["H"], T_ = d["T"], C = d["C"], GH = d["GH"], GW = d["GW"], Dh = d["Dh"];
    auto y = rd<T>("rope.x"), dx = rd<T>("rope.dy");
    rope_forward(y.data(), B, H, T_, C, GH, GW, Dh);
    rope_backward(dx.data(), B, H, T_, C, GH, GW, Dh);
    golden_expect_close("rope.y", y.data(), golden_read(f, "rope.y"), tol);
    golden_expect_close("rope.dx", dx.data(), golden_read(f, "rope.dx"), tol);
  }
}

}  // namespace

TEST(LayersGolden, Float64) { check_all<double>(1e-12); }
TEST(LayersGolden, Float32) { check_all<float>(1e-5); }

// The vectorized float GELU (model/simd.h lanes, scalar tail) against the double formula with std::erf, over
// every regime: both signs, |x| up to 12 (erf saturated, exp underflowing), zero, and a length that is not a
// multiple of the vector width and crosses the parallel chunk boundary.
TEST(LayersGolden, GeluFloatKernelsMatchTheErfFormula) {
  const int64_t n = 8192 + 8192 + 13;
  const std::size_t un = static_cast<std::size_t>(n);
  std::vector<float> x(un), y(un), dy(un), dx(un, 0.25f);
  std::vector<double> xd(un), yd(un), dyd(un), dxd(un, 0.25);
  for (int64_t i = 0; i < n; ++i) {
    x[std::size_t(i)] = float(-12.0 + 24.0 * double(i) / double(n - 1));
    dy[std::size_t(i)] = float(0.5 + std::sin(double(i)));
    xd[std::size_t(i)] = x[std::size_t(i)], dyd[std::size_t(i)] = dy[std::size_t(i)];
  }
  x[std::size_t(n / 2)] = 0.0f, xd[std::size_t(n / 2)] = 0.0;
  gelu_forward(y.data(), x.data(), n);
  gelu_forward(yd.data(), xd.data(), n);
  gelu_backward(dx.data(), dy.data(), x.data(), n);  // accumulates onto 0.25
  gelu_backward(dxd.data(), dyd.data(), xd.data(), n);
  double ey = 0, edx = 0;
  for (std::size_t i = 0; i < std::size_t(n); ++i) {
    ey = std::max(ey, std::abs(double(y[i]) - yd[i]) / (1.0 + std::abs(xd[i])));
    edx = std::max(edx, std::abs(double(dx[i]) - dxd[i]) / (1.0 + std::abs(dyd[i])));
  }
  EXPECT_LT(ey, 1e-6);
  EXPECT_LT(edx, 2e-6);
  EXPECT_EQ(y[std::size_t(n / 2)], 0.0f);
  EXPECT_EQ(y[0], -0.0f);  // gelu(-12) underflows to (−)0
  EXPECT_EQ(y[std::size_t(n - 1)], 12.0f);
}
