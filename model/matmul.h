// matmul.h — every matmul of jwm: oneDNN primitives on our own memory, and a plain reference.
// defines: Precision, MatmulCtx, matmul_strided, matmul_ref, matmul_measure_peak_gflops, bf16 helpers
//
// One entry point describes a (batched) product by explicit strides, so transposes are strides, never
// copies (oneDNN's cpu_sgemm_and_matmul example):
//   C[b, m, n] (= or +=) alpha · Σ_k A[b, m, k] · B[b, k, n]  (+ bias[n])
// A element (b, m, k) lives at A + b·sAb + m·sAm + k·sAk; likewise B (b, k, n) and C (b, m, n) with
// row stride ldc and unit column stride. A primitive is created once per distinct shape/stride/flag set
// and cached in the MatmulCtx (Note [Primitives once per shape]).
//
// Precision::bf16 rounds A and B to bf16 (round-to-nearest-even) into ctx scratch and multiplies with
// fp32 accumulation and fp32 output; parameters stay fp32 masters (see docs/performance.md). On CPUs
// without bf16 matmul kernels in oneDNN (below AVX-512) the mode is emulated: the same bf16-rounded inputs,
// multiplied by the fp32 kernels (exact products, fp32 accumulation) — the numbers of bf16, not its speed.
#pragma once
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

namespace jwm {

enum class Precision { fp32, bf16 };
Precision precision_parse(const std::string& s);  // "fp32" | "bf16"
const char* precision_name(Precision p);

struct MatmulStats {
  int64_t calls = 0;
  double flops = 0;  // 2·M·N·K per call, summed over every matmul executed (batched: ×batch)
  int64_t primitives = 0;
  double seconds = 0;  // wall time inside matmul calls (bf16 packing included)
  double attention_seconds = 0;  // wall time inside the fused attention kernels (their products and softmax)
};

struct MatmulCtx {
  explicit MatmulCtx(Precision p = Precision::fp32);
  ~MatmulCtx();
  MatmulCtx(const MatmulCtx&) = delete;
  MatmulCtx& operator=(const MatmulCtx&) = delete;

  Precision precision;
  MatmulStats stats;
  // block_forward/block_backward run the fused attention (model/attention_fused.h) unless this is set; the
  // reference attention of model/layers.h is the test oracle and needs the probability-sized caches.
  bool attention_reference = false;
  // Called after every matmul when set: the trainer drives the progress of its non-blocking gradient
  // all-reduce from here (Note [MPI progress] in comm/grad_reduce.h), a few dozen times per block backward
  // instead of once per block. Must be cheap when there is nothing to progress.
  std::function<void()> after_call;
  struct Impl;
  std::unique_ptr<Impl> impl;
};

struct MatA {
  const void* p;
  int64_t sb, sm, sk;  // batch, row (m), col (k) strides in elements
};
struct MatB {
  const void* p;
  int64_t sb, sk, sn;
};

// float: through oneDNN (precision of ctx). double: plain reference loops (for finite-difference tests).
void matmul_strided(MatmulCtx& mm, float* C, int64_t sCb, int64_t ldc, const float* A, int64_t sAb, int64_t sAm,
                    int64_t sAk, const float* B, int64_t sBb, int64_t sBk, int64_t sBn, const float* bias,
                    int64_t batch, int64_t M, int64_t N, int64_t K, float alpha, bool accumulate);
void matmul_strided(MatmulCtx& mm, double* C, int64_t sCb, int64_t ldc, const double* A, int64_t sAb, int64_t sAm,
                    int64_t sAk, const double* B, int64_t sBb, int64_t sBk, int64_t sBn, const double* bias,
                    int64_t batch, int64_t M, int64_t N, int64_t K, double alpha, bool accumulate);

// The plain reference (test oracle, never used on the hot path).
template <class T>
void matmul_ref(T* C, int64_t sCb, int64_t ldc, const T* A, int64_t sAb, int64_t sAm, int64_t sAk, const T* B,
                int64_t sBb, int64_t sBk, int64_t sBn, const T* bias, int64_t batch, int64_t M, int64_t N, int64_t K,
                T alpha, bool accumulate);

// True if oneDNN multiplies bf16 natively on this CPU (else Precision::bf16 is emulated in fp32).
bool matmul_bf16_native();

// Round-to-nearest-even fp32 → bf16 → fp32 (what the bf16 mode does to matmul inputs).
float bf16_round(float x);
void bf16_round_inplace(float* x, int64_t n);

// GEMM peak this machine reaches through oneDNN for the precision: best of `reps` runs of an
// (M×K)·(K×N) product with M = N = K = size. Returns GFLOP/s. Where bf16 is emulated, its peak is fp32's.
double matmul_measure_peak_gflops(Precision p, int64_t size = 2048, int reps = 5);

}  // namespace jwm
