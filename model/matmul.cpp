// matmul.cpp — oneDNN matmul primitives cached per shape, the bf16 input rounding, and the reference loops.
//
// Note [Primitives once per shape]: a primitive (and its memory objects) is created the first time a
// (precision, batch, M, N, K, strides, bias, alpha, accumulate) combination is seen, then reused with
// set_data_handle. The predictor issues a fixed set of shapes per step, so after the first step no
// primitive is ever created again (MatmulStats::primitives stays constant; tested).
#include "model/matmul.h"

#include <omp.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cstring>
#include <map>
#include <oneapi/dnnl/dnnl.hpp>
#include <vector>

#include "base/check.h"
#include "base/half.h"

namespace jwm {


namespace {

struct Entry {
  dnnl::matmul prim;
  dnnl::memory a, b, c, bias;
  std::unordered_map<int, dnnl::memory> args;  // built once; execution only swaps data handles
};

// (precision, batch, M, N, K, 7 strides, ldc, bias?, accumulate?, alpha bits)
using Key = std::array<int64_t, 16>;

}  // namespace

struct MatmulCtx::Impl {
  dnnl::engine eng{dnnl::engine::kind::cpu, 0};
  dnnl::stream strm{eng};
  std::map<Key, Entry> cache;
  std::vector<uint16_t> abuf, bbuf;  // bf16 packed inputs, grown to the largest view seen
  std::vector<float> afbuf, bfbuf;   // bf16-rounded inputs in fp32 (emulated bf16), likewise
};

MatmulCtx::MatmulCtx(Precision p) : precision(p), impl(std::make_unique<Impl>()) {}

bool matmul_bf16_native() {
  // oneDNN 2.x implements bf16 matmul only from AVX-512 (avx512_core) up; elsewhere creating the primitive
  // fails, and the bf16 mode is emulated (see matmul.h).
  static const bool native = [] {
    try {
      dnnl::engine eng(dnnl::engine::kind::cpu, 0);
      using dt = dnnl::memory::data_type;
      dnnl::memory::desc a({1, 16, 16}, dt::bf16, {256, 16, 1}), c({1, 16, 16}, dt::f32, {256, 16, 1});
      dnnl::matmul::primitive_desc pd(dnnl::matmul::desc(a, a, c), eng);
      return true;
    } catch (const dnnl::error&) {
      return false;
    }
  }();
  return native;
}
MatmulCtx::~MatmulCtx() = default;

float bf16_round(float x) { return bf16_to_f32(f32_to_bf16(x)); }
void bf16_round_inplace(float* x, int64_t n) {
#pragma omp parallel for schedule(static)
  for (int64_t i = 0; i < n; ++i) x[i] = bf16_round(x[i]);
}

// Packs the strided view (batch, R, Cc) with strides (sb, sr, sc) into a dense bf16 buffer that keeps the
// view's stride order (row-major if sr >= sc, else column-major), and returns the dense strides.
template <class Out, class Conv>
static void pack_rounded(std::vector<Out>& dst, Conv conv, const float* src, int64_t batch, int64_t R, int64_t Cc,
                         int64_t sb, int64_t sr, int64_t sc, int64_t& db, int64_t& dr, int64_t& dc) {
  const int64_t n = batch * R * Cc;
  if (int64_t(dst.size()) < n) dst.resize(std::size_t(n));
  Out* d = dst.data();
  const bool row_major = sr >= sc;
  db = R * Cc;
  dr = row_major ? Cc : 1;
  dc = row_major ? 1 : R;
  const int64_t outer = row_major ? R : Cc, inner = row_major ? Cc : R;
  const int64_t so = row_major ? sr : sc, si = row_major ? sc : sr;
#pragma omp parallel for collapse(2) schedule(static)
  for (int64_t b = 0; b < batch; ++b)
    for (int64_t o = 0; o < outer; ++o) {
      const float* s = src + b * sb + o * so;
      Out* t = d + b * db + o * inner;
      for (int64_t i = 0; i < inner; ++i) t[i] = conv(s[i * si]);
    }
}
static void pack_bf16(std::vector<uint16_t>& dst, const float* src, int64_t batch, int64_t R, int64_t Cc, int64_t sb,
                      int64_t sr, int64_t sc, int64_t& db, int64_t& dr, int64_t& dc) {
  pack_rounded(dst, [](float x) { return f32_to_bf16(x); }, src, batch, R, Cc, sb, sr, sc, db, dr, dc);
}
static void pack_bf16_as_f32(std::vector<float>& dst, const float* src, int64_t batch, int64_t R, int64_t Cc,
                             int64_t sb, int64_t sr, int64_t sc, int64_t& db, int64_t& dr, int64_t& dc) {
  pack_rounded(dst, [](float x) { return bf16_round(x); }, src, batch, R, Cc, sb, sr, sc, db, dr, dc);
}

void matmul_strided(MatmulCtx& mm, float* C, int64_t sCb, int64_t ldc, const float* A, int64_t sAb, int64_t sAm,
                    int64_t sAk, const float* B, int64_t sBb, int64_t sBk, int64_t sBn, const float* bias,
                    int64_t batch, int64_t M, int64_t N, int64_t K, float alpha, bool accumulate) {
  JWM_CHECK(batch > 0 && M > 0 && N > 0 && K > 0, "matmul: empty dims batch={} M={} N={} K={}", batch, M, N, K);
  JWM_CHECK(!(bias && alpha != 1.0f), "matmul: bias with alpha != 1 is not supported");
  auto& I = *mm.impl;
  const auto t_start = std::chrono::steady_clock::now();
  const bool emulate = mm.precision == Precision::bf16 && !matmul_bf16_native();
  const bool bf = mm.precision == Precision::bf16 && !emulate;
  const void* Ap = A;
  const void* Bp = B;
  if (bf) {
    pack_bf16(I.abuf, A, batch, M, K, sAb, sAm, sAk, sAb, sAm, sAk);
    pack_bf16(I.bbuf, B, batch, K, N, sBb, sBk, sBn, sBb, sBk, sBn);
    Ap = I.abuf.data();
    Bp = I.bbuf.data();
  } else if (emulate) {
    // the same inputs as the native path (bf16-rounded), held in fp32: a product of two bf16 values is exact
    // in fp32, so this is bf16 × bf16 with fp32 accumulation, as the native kernels compute it
    pack_bf16_as_f32(I.afbuf, A, batch, M, K, sAb, sAm, sAk, sAb, sAm, sAk);
    pack_bf16_as_f32(I.bfbuf, B, batch, K, N, sBb, sBk, sBn, sBb, sBk, sBn);
    Ap = I.afbuf.data();
    Bp = I.bfbuf.data();
  }
  if (batch == 1) {
    // a unit batch dim must still look outermost, or oneDNN reads the layout as permuted ("bca") and
    // falls back from brgemm to a slower gemm
    sAb = std::max(M * sAm, K * sAk);
    sBb = std::max(K * sBk, N * sBn);
    sCb = M * ldc;
  }
  int32_t abits;
  std::memcpy(&abits, &alpha, 4);
  const Key key{int64_t(bf), batch, M, N, K, sAb, sAm, sAk, sBb, sBk, sBn, sCb, ldc, bias != nullptr, accumulate, abits};
  auto it = I.cache.find(key);
  if (it == I.cache.end()) {
    using dt = dnnl::memory::data_type;
    const dt in_t = bf ? dt::bf16 : dt::f32;
    dnnl::memory::desc a_md({batch, M, K}, in_t, {sAb, sAm, sAk});
    dnnl::memory::desc b_md({batch, K, N}, in_t, {sBb, sBk, sBn});
    dnnl::memory::desc c_md({batch, M, N}, dt::f32, {sCb, ldc, 1});
    dnnl::memory::desc bias_md({1, 1, N}, dt::f32, {N, N, 1});
    dnnl::primitive_attr attr;
    if (accumulate) {
      dnnl::post_ops po;
      po.append_sum(1.0f);
      attr.set_post_ops(po);
    }
    if (alpha != 1.0f) attr.set_output_scales(0, {alpha});
    auto desc = bias ? dnnl::matmul::desc(a_md, b_md, bias_md, c_md) : dnnl::matmul::desc(a_md, b_md, c_md);
    dnnl::matmul::primitive_desc pd(desc, attr, I.eng);
    Entry e;
    e.prim = dnnl::matmul(pd);
    e.a = dnnl::memory(a_md, I.eng, DNNL_MEMORY_NONE);
    e.b = dnnl::memory(b_md, I.eng, DNNL_MEMORY_NONE);
    e.c = dnnl::memory(c_md, I.eng, DNNL_MEMORY_NONE);
    e.args = {{DNNL_ARG_SRC, e.a}, {DNNL_ARG_WEIGHTS, e.b}, {DNNL_ARG_DST, e.c}};
    if (bias) {
      e.bias = dnnl::memory(bias_md, I.eng, DNNL_MEMORY_NONE);
      e.args.emplace(DNNL_ARG_BIAS, e.bias);
    }
    it = I.cache.emplace(key, std::move(e)).first;
    ++mm.stats.primitives;
  }
  Entry& e = it->second;
  e.a.set_data_handle(const_cast<void*>(Ap));
  e.b.set_data_handle(const_cast<void*>(Bp));
  e.c.set_data_handle(C);
  if (bias) e.bias.set_data_handle(const_cast<float*>(bias));
  e.prim.execute(I.strm, e.args);
  I.strm.wait();
  mm.stats.seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
  mm.stats.calls += 1;
  mm.stats.flops += 2.0 * double(batch) * double(M) * double(N) * double(K);
  if (mm.after_call) mm.after_call();
}

template <class T>
void matmul_ref(T* C, int64_t sCb, int64_t ldc, const T* A, int64_t sAb, int64_t sAm, int64_t sAk, const T* B,
                int64_t sBb, int64_t sBk, int64_t sBn, const T* bias, int64_t batch, int64_t M, int64_t N, int64_t K,
                T alpha, bool accumulate) {
  // threads only pay off above a few thousand multiply-adds (finite-difference tests call this a lot)
#pragma omp parallel for collapse(2) schedule(static) if (batch * M * N * K > (1 << 15))
  for (int64_t b = 0; b < batch; ++b)
    for (int64_t m = 0; m < M; ++m)
      for (int64_t n = 0; n < N; ++n) {
        // accumulate in double whatever T is: the oracle must be more accurate than what it checks
        double s = 0;
        for (int64_t k = 0; k < K; ++k) s += double(A[b * sAb + m * sAm + k * sAk]) * double(B[b * sBb + k * sBk + n * sBn]);
        s *= double(alpha);
        if (bias) s += double(bias[n]);
        T& c = C[b * sCb + m * ldc + n];
        c = accumulate ? T(double(c) + s) : T(s);
      }
}
template void matmul_ref<float>(float*, int64_t, int64_t, const float*, int64_t, int64_t, int64_t, const float*,
                                int64_t, int64_t, int64_t, const float*, int64_t, int64_t, int64_t, int64_t, float, bool);
template void matmul_ref<double>(double*, int64_t, int64_t, const double*, int64_t, int64_t, int64_t, const double*,
                                 int64_t, int64_t, int64_t, const double*, int64_t, int64_t, int64_t, int64_t, double,
                                 bool);

void matmul_strided(MatmulCtx& mm, double* C, int64_t sCb, int64_t ldc, const double* A, int64_t sAb, int64_t sAm,
                    int64_t sAk, const double* B, int64_t sBb, int64_t sBk, int64_t sBn, const double* bias,
                    int64_t batch, int64_t M, int64_t N, int64_t K, double alpha, bool accumulate) {
  matmul_ref<double>(C, sCb, ldc, A, sAb, sAm, sAk, B, sBb, sBk, sBn, bias, batch, M, N, K, alpha, accumulate);
  mm.stats.calls += 1;
  mm.stats.flops += 2.0 * double(batch) * double(M) * double(N) * double(K);
  if (mm.after_call) mm.after_call();
}

double matmul_measure_peak_gflops(Precision p, int64_t size, int reps) {
  if (p == Precision::bf16 && !matmul_bf16_native()) p = Precision::fp32;  // emulated bf16 runs the fp32 kernels
  MatmulCtx mm(Precision::fp32);
  auto& I = *mm.impl;
  using dt = dnnl::memory::data_type;
  const dt in_t = p == Precision::bf16 ? dt::bf16 : dt::f32;
  const int64_t n = size;
  dnnl::memory::desc a_md({n, n}, in_t, {n, 1}), b_md({n, n}, in_t, {n, 1}), c_md({n, n}, dt::f32, {n, 1});
  dnnl::matmul::primitive_desc pd(dnnl::matmul::desc(a_md, b_md, c_md), I.eng);
  dnnl::matmul prim(pd);
  const std::size_t esz = p == Precision::bf16 ? 2 : 4;
  std::vector<char> a(std::size_t(n * n) * esz), b(std::size_t(n * n) * esz);
  std::vector<float> c(std::size_t(n * n));
  // small non-zero values so denormals cannot distort the timing
  if (p == Precision::bf16) {
    auto* ap = reinterpret_cast<uint16_t*>(a.data());
    auto* bp = reinterpret_cast<uint16_t*>(b.data());
    for (int64_t i = 0; i < n * n; ++i) ap[i] = bp[i] = f32_to_bf16(0.001f * float(i % 17));
  } else {
    auto* ap = reinterpret_cast<float*>(a.data());
    auto* bp = reinterpret_cast<float*>(b.data());
    for (int64_t i = 0; i < n * n; ++i) ap[i] = bp[i] = 0.001f * float(i % 17);
  }
  dnnl::memory am(a_md, I.eng, a.data()), bm(b_md, I.eng, b.data()), cm(c_md, I.eng, c.data());
  double best = 0;
  for (int r = 0; r < reps + 1; ++r) {
    auto t0 = std::chrono::steady_clock::now();
    prim.execute(I.strm, {{DNNL_ARG_SRC, am}, {DNNL_ARG_WEIGHTS, bm}, {DNNL_ARG_DST, cm}});
    I.strm.wait();
    double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (r > 0) best = std::max(best, 2.0 * double(n) * double(n) * double(n) / s / 1e9);  // first run warms up
  }
  return best;
}

}  // namespace jwm
