// The compiled PPO minibatch step of safecrl/algos/fused.py (FlatNetworks.train_step).
//
// The same computation as the eager path (ppo_gradients, then FlatNetworks.step): the actor and
// both critics as one batched MLP over one flat parameter buffer, the hand-written backward of
// PPO's clipped surrogate and the critics' squared errors, a closed-form actor penalty, a mask of
// frozen actor entries, the finite check, per-network (or joint) gradient clipping and Adam.
// Written against ATen for the matrix products (or oneDNN's micro-kernels: Matmul below) and as
// plain loops for everything elementwise, so a step costs a handful of BLAS calls instead of ~60
// dispatched torch operations. Shapes are runtime arguments: one build serves every network size
// and minibatch, the last partial one included.
#include <torch/extension.h>
#include <ATen/native/CPUBlas.h>

#include <algorithm>
#include <cmath>
#include <memory>
#include <tuple>
#include <utility>
#include <vector>
#if defined(__SSE2__)
#include <immintrin.h>
#endif

// The hidden layers' activation (in place, on a contiguous layer output): relu; tanh by ATen
// (MKL's vector tanh); or tanh as a 13/6-degree rational function of x (Eigen's fast tanh
// coefficients: within 6 float ulps of tanh, 0.7 on average, clamped to [-1, 1]), sixteen lanes
// at a time with AVX-512, eight with AVX2 or four with SSE, several times cheaper than MKL's tanh
// on the CPUs measured (it was a third of a minibatch step: docs/performance.md). NaN passes
// through (the finite check then sees it).
enum Activation : int64_t { RELU = 0, TANH = 1, TANH_RATIONAL = 2 };

// The rational tanh's numerator p (odd, divided by x) and denominator q (even), in x^2.
#define TANH_P(v2, mul, add, c) \
  add(mul(v2, add(mul(v2, add(mul(v2, add(mul(v2, add(mul(v2, add(mul(v2, c(-2.76076847742355e-16f)), \
      c(2.00018790482477e-13f))), c(-8.60467152213735e-11f))), c(5.12229709037114e-08f))), \
      c(1.48572235717979e-05f))), c(6.37261928875436e-04f))), c(4.89352455891786e-03f))
#define TANH_Q(v2, mul, add, c) \
  add(mul(v2, add(mul(v2, add(mul(v2, c(1.19825839466702e-06f)), c(1.18534705686654e-04f))), \
      c(2.26843463243900e-03f))), c(4.89352518554385e-03f))

static inline float mul_s(float a, float b) { return a * b; }
static inline float add_s(float a, float b) { return a + b; }
static inline float set_s(float a) { return a; }

// One element; the vector loops below compute each lane with the same operations in the same
// order (no fused multiply-adds), so all give the same bits. The clamps keep NaN (std::max and
// std::min return their first argument when it is unordered, as maxps/minps their second).
static inline float tanh_rational(float x) {
  const float v = std::min(std::max(x, -9.0f), 9.0f);
  const float v2 = v * v;
  const float r = v * TANH_P(v2, mul_s, add_s, set_s) / TANH_Q(v2, mul_s, add_s, set_s);
  return std::min(std::max(r, -1.0f), 1.0f);  // the rational overshoots 1 by an ulp near 9
}

// The rational tanh in place over x[k, n), WIDTH lanes at a time with one instruction set's
// intrinsics (V its vector type, P its prefix: _mm or _mm512), each lane the same operations in
// the same order as tanh_rational, so every width gives the same bits (no fused multiply-adds:
// the build has -ffp-contract=off). Leaves k at the first element it did not do.
#define TANH_RATIONAL_LANES(x, k, n, WIDTH, V, P)                                              \
  do {                                                                                         \
    const V lo = P##_set1_ps(-9.0f), hi = P##_set1_ps(9.0f);                                   \
    const V minus_one = P##_set1_ps(-1.0f), one = P##_set1_ps(1.0f);                           \
    for (; k + WIDTH <= n; k += WIDTH) {                                                       \
      const V v = P##_min_ps(hi, P##_max_ps(lo, P##_loadu_ps(x + k)));                         \
      const V v2 = P##_mul_ps(v, v);                                                           \
      const V r = P##_div_ps(P##_mul_ps(v, TANH_P(v2, P##_mul_ps, P##_add_ps, P##_set1_ps)),   \
                             TANH_Q(v2, P##_mul_ps, P##_add_ps, P##_set1_ps));                 \
      P##_storeu_ps(x + k, P##_min_ps(one, P##_max_ps(minus_one, r)));                         \
    }                                                                                          \
  } while (0)

#if defined(__x86_64__) && defined(__GNUC__)
#define X86_VECTOR_LANES 1
// Sixteen lanes at a time where the CPU has AVX-512, eight where it has AVX2 (checked at run
// time, so one build serves every x86 CPU). Each goes on from k and returns where it stopped.
__attribute__((target("avx512f"))) static int64_t tanh_rational_avx512_(float* x, int64_t k, int64_t n) {
  TANH_RATIONAL_LANES(x, k, n, 16, __m512, _mm512);
  return k;
}
__attribute__((target("avx2"))) static int64_t tanh_rational_avx2_(float* x, int64_t k, int64_t n) {
  TANH_RATIONAL_LANES(x, k, n, 8, __m256, _mm256);
  return k;
}
static const bool cpu_has_avx512 = __builtin_cpu_supports("avx512f");
static const bool cpu_has_avx2 = __builtin_cpu_supports("avx2");
#endif

static void tanh_rational_(float* x, int64_t n) {
  int64_t k = 0;
#if defined(X86_VECTOR_LANES)
  if (cpu_has_avx512) k = tanh_rational_avx512_(x, k, n);
  if (cpu_has_avx2) k = tanh_rational_avx2_(x, k, n);
#endif
#if defined(__SSE2__)
  TANH_RATIONAL_LANES(x, k, n, 4, __m128, _mm);
#endif
  for (; k < n; ++k) x[k] = tanh_rational(x[k]);
}

static void activate_(at::Tensor& h, int64_t activation) {
  if (activation == RELU) {
    h.relu_();
  } else if (activation == TANH) {
    h.tanh_();
  } else {
    tanh_rational_(h.data_ptr<float>(), h.numel());
  }
}

static void activate_ptr_(float* x, int64_t n, int64_t activation) {
  if (activation == TANH_RATIONAL) {
    tanh_rational_(x, n);
  } else {
    at::Tensor h = at::from_blob(x, {n}, at::TensorOptions().dtype(at::kFloat));
    activate_(h, activation);
  }
}

// The sum of g[j]^2 over [0, n) in double, in SQUARE_LANES partial sums (entry j goes to sum
// j mod SQUARE_LANES, each in index order), then added pairwise in a fixed tree: the same bits
// at every vector width (a float's square is exact in double, so only the sums round), and a
// fraction of one sequential sum's time, whose every add waits for the last.
constexpr int64_t SQUARE_LANES = 16;
// always inlined, so each caller's instruction set compiles it (the lanes stay the same)
static inline __attribute__((always_inline)) double sum_of_squares_in_lanes(const float* g, int64_t n) {
  double acc[SQUARE_LANES] = {};
  int64_t j = 0;
  for (; j + SQUARE_LANES <= n; j += SQUARE_LANES)
    for (int64_t k = 0; k < SQUARE_LANES; ++k) acc[k] += static_cast<double>(g[j + k]) * g[j + k];
  for (int64_t k = 0; j + k < n; ++k) acc[k] += static_cast<double>(g[j + k]) * g[j + k];
  for (int64_t width = SQUARE_LANES / 2; width > 0; width /= 2)
    for (int64_t k = 0; k < width; ++k) acc[k] += acc[k + width];
  return acc[0];
}

#if defined(X86_VECTOR_LANES)
__attribute__((target("avx2"))) static double sum_of_squares_avx2_(const float* g, int64_t n) {
  return sum_of_squares_in_lanes(g, n);
}
#endif

static double sum_of_squares(const float* g, int64_t n) {
#if defined(X86_VECTOR_LANES)
  if (cpu_has_avx2) return sum_of_squares_avx2_(g, n);
#endif
  return sum_of_squares_in_lanes(g, n);
}

// The step's elementwise loops: tanh's backward (g *= 1 - h^2) and Adam's update of one row.
// Each element's operations are the same, in the same order, at every vector width (no
// contractions: the build has -ffp-contract=off; sqrt and division round exactly), so the
// versions give the same bits; the wrappers below compile them per instruction set (the build's
// own SSE2 does four lanes, AVX-512 sixteen) and the CPU picks one at run time.
static inline __attribute__((always_inline)) void tanh_backward_loop(float* __restrict g, const float* __restrict h,
                                                                     int64_t n) {
  for (int64_t k = 0; k < n; ++k) g[k] *= 1.0f - h[k] * h[k];
}

struct AdamConstants {
  float step_size, eps_hat, scale, weight_decay, w1, w2;  // w1 = 1 - beta1, w2 = 1 - beta2
};

// torch's Adam (lerp for weights below 0.5; the bias corrections folded into step_size and
// eps_hat) on params p, moments m and v, from the raw gradient g times the clip's scale
static inline __attribute__((always_inline)) void adam_loop(float* __restrict p, float* __restrict m,
                                                            float* __restrict v, const float* __restrict g,
                                                            int64_t n, const AdamConstants& c) {
  for (int64_t j = 0; j < n; ++j) {
    const float gj = g[j] * c.scale + c.weight_decay * p[j];
    m[j] += c.w1 * (gj - m[j]);
    v[j] += c.w2 * (gj * gj - v[j]);
    p[j] -= c.step_size * m[j] / (std::sqrt(v[j]) + c.eps_hat);
  }
}

#if defined(X86_VECTOR_LANES)
#define WIDE_TARGET __attribute__((target("avx512f,prefer-vector-width=512")))
WIDE_TARGET static void tanh_backward_avx512_(float* g, const float* h, int64_t n) { tanh_backward_loop(g, h, n); }
__attribute__((target("avx2"))) static void tanh_backward_avx2_(float* g, const float* h, int64_t n) {
  tanh_backward_loop(g, h, n);
}
WIDE_TARGET static void adam_avx512_(float* p, float* m, float* v, const float* g, int64_t n, const AdamConstants& c) {
  adam_loop(p, m, v, g, n, c);
}
__attribute__((target("avx2"))) static void adam_avx2_(float* p, float* m, float* v, const float* g, int64_t n,
                                                       const AdamConstants& c) {
  adam_loop(p, m, v, g, n, c);
}
#endif

static void tanh_backward(float* g, const float* h, int64_t n) {
#if defined(X86_VECTOR_LANES)
  if (cpu_has_avx512) return tanh_backward_avx512_(g, h, n);
  if (cpu_has_avx2) return tanh_backward_avx2_(g, h, n);
#endif
  tanh_backward_loop(g, h, n);
}

static void adam(float* p, float* m, float* v, const float* g, int64_t n, const AdamConstants& c) {
#if defined(X86_VECTOR_LANES)
  if (cpu_has_avx512) return adam_avx512_(p, m, v, g, n, c);
  if (cpu_has_avx2) return adam_avx2_(p, m, v, g, n, c);
#endif
  adam_loop(p, m, v, g, n, c);
}

// For the tests: sum_of_squares over a contiguous float tensor.
double sum_of_squares_of(at::Tensor g) {
  TORCH_CHECK(g.is_contiguous() && g.scalar_type() == at::kFloat, "sum_of_squares: a contiguous float tensor");
  return sum_of_squares(g.data_ptr<float>(), g.numel());
}

// The minibatch step's matrix products: ATen's baddbmm/bmm (MKL's sgemm, the rounding of runs
// made before commit 699b228, 2026-12-24), or oneDNN's brgemm micro-kernels, generated for each
// shape at its first use and 2-5x faster than MKL's sgemm at these sizes (64-128 rows, 4-128
// wide), each net's product on its own. The same products, another summation order in some
// shapes. Under MATMUL_BRGEMM rollout inference (a few rows) runs as plain loops (PlainForward
// below); under MATMUL_ATEN through ATen's baddbmm, as it did under both before 2026-12-25.
enum Matmul : int64_t { MATMUL_ATEN = 0, MATMUL_BRGEMM = 1 };

// C (M x N, row stride ldc) = A (M x K) B (K x N), or C += A B; all row-major. On a CPU below
// AVX2 torch runs its own gemm inside brgemm; a torch without brgemm gets ATen's mm here.
static inline void matmul(int64_t M, int64_t N, int64_t K, const float* A, int64_t lda,
                          const float* B, int64_t ldb, float* C, int64_t ldc, bool add_C) {
#if defined(CPUBLAS_BRGEMM_F32F32F32)
  at::native::cpublas::brgemm(M, N, K, lda, ldb, ldc, add_C, A, B, C, false);
#else
  const auto f32 = at::TensorOptions().dtype(at::kFloat);
  const at::Tensor a = at::from_blob(const_cast<float*>(A), {M, K}, {lda, 1}, f32);
  const at::Tensor b = at::from_blob(const_cast<float*>(B), {K, N}, {ldb, 1}, f32);
  at::Tensor c = at::from_blob(C, {M, N}, {ldc, 1}, f32);
  if (add_C) {
    c.addmm_(a, b);
  } else {
    at::mm_out(c, a, b);
  }
#endif
}

// dst[c * ldd + r] = src[r * ld + c] over rows [r_begin, r_end) and columns [c_begin, c_end), in
// 16 x 16 blocks: a 128 x 128 transpose row by row strides 512 bytes and takes 20x as long.
static void transpose_part(const float* src, int64_t ld, float* dst, int64_t ldd, int64_t r_begin,
                           int64_t r_end, int64_t c_begin, int64_t c_end) {
  constexpr int64_t block = 16;
  for (int64_t r0 = r_begin; r0 < r_end; r0 += block)
    for (int64_t c0 = c_begin; c0 < c_end; c0 += block) {
      const int64_t r1 = std::min(r_end, r0 + block), c1 = std::min(c_end, c0 + block);
      for (int64_t c = c0; c < c1; ++c)
        for (int64_t r = r0; r < r1; ++r) dst[c * ldd + r] = src[r * ld + c];
    }
}

#if defined(X86_VECTOR_LANES)
// The whole 8 x 8 blocks of [r_begin, r_end) x [c_begin, c_end) with AVX2's shuffles (a 128-wide
// minibatch step's transposes in about half the loops' time), the edges past them by the loops.
__attribute__((target("avx2"))) static void transpose_blocks_avx2_(
    const float* src, int64_t ld, float* dst, int64_t ldd, int64_t r_begin, int64_t r_end,
    int64_t c_begin, int64_t c_end) {
  const int64_t r8 = r_begin + (r_end - r_begin) / 8 * 8, c8 = c_begin + (c_end - c_begin) / 8 * 8;
  for (int64_t r0 = r_begin; r0 < r8; r0 += 8)
    for (int64_t c0 = c_begin; c0 < c8; c0 += 8) {
      const float* s = src + r0 * ld + c0;
      __m256 r[8], t[8], u[8];
      for (int k = 0; k < 8; ++k) r[k] = _mm256_loadu_ps(s + k * ld);
      for (int k = 0; k < 8; k += 2) {
        t[k] = _mm256_unpacklo_ps(r[k], r[k + 1]);      // a0 b0 a1 b1 | a4 b4 a5 b5
        t[k + 1] = _mm256_unpackhi_ps(r[k], r[k + 1]);  // a2 b2 a3 b3 | a6 b6 a7 b7
      }
      for (int k = 0; k < 8; k += 4) {
        u[k] = _mm256_shuffle_ps(t[k], t[k + 2], _MM_SHUFFLE(1, 0, 1, 0));      // column 0 | 4
        u[k + 1] = _mm256_shuffle_ps(t[k], t[k + 2], _MM_SHUFFLE(3, 2, 3, 2));  // column 1 | 5
        u[k + 2] = _mm256_shuffle_ps(t[k + 1], t[k + 3], _MM_SHUFFLE(1, 0, 1, 0));  // 2 | 6
        u[k + 3] = _mm256_shuffle_ps(t[k + 1], t[k + 3], _MM_SHUFFLE(3, 2, 3, 2));  // 3 | 7
      }
      float* d = dst + c0 * ldd + r0;
      for (int k = 0; k < 4; ++k) {
        _mm256_storeu_ps(d + k * ldd, _mm256_permute2f128_ps(u[k], u[k + 4], 0x20));
        _mm256_storeu_ps(d + (k + 4) * ldd, _mm256_permute2f128_ps(u[k], u[k + 4], 0x31));
      }
    }
  transpose_part(src, ld, dst, ldd, r_begin, r8, c8, c_end);  // the columns past the blocks
  transpose_part(src, ld, dst, ldd, r8, r_end, c_begin, c_end);  // the rows past them, every column
}

// The whole 16 x 16 blocks with AVX-512's shuffles, the strips past them by the AVX2 blocks. Each
// store is a whole cache line: a minibatch of 256 rows strides 1 KB between the destination's
// rows, where the 8 x 8 blocks' half-line stores ran at a third of this speed (256 x 128: 26 ->
// 8 µs alone on the AVX-512 EPYC).
__attribute__((target("avx512f"))) static void transpose_blocks_avx512_(
    const float* src, int64_t rows, int64_t cols, int64_t ld, float* dst) {
  const int64_t rows16 = rows / 16 * 16, cols16 = cols / 16 * 16;
  for (int64_t r0 = 0; r0 < rows16; r0 += 16)
    for (int64_t c0 = 0; c0 < cols16; c0 += 16) {
      const float* s = src + r0 * ld + c0;
      __m512 r[16], t[16];
      for (int k = 0; k < 16; ++k) r[k] = _mm512_loadu_ps(s + k * ld);
      for (int k = 0; k < 16; k += 2) {  // per 128-bit lane: a0 b0 a1 b1 and a2 b2 a3 b3
        t[k] = _mm512_unpacklo_ps(r[k], r[k + 1]);
        t[k + 1] = _mm512_unpackhi_ps(r[k], r[k + 1]);
      }
      // r[4g + j], 128-bit lane L: column 4L + j of rows 4g .. 4g + 3
      for (int k = 0; k < 16; k += 4) {
        r[k] = _mm512_shuffle_ps(t[k], t[k + 2], 0x44);
        r[k + 1] = _mm512_shuffle_ps(t[k], t[k + 2], 0xEE);
        r[k + 2] = _mm512_shuffle_ps(t[k + 1], t[k + 3], 0x44);
        r[k + 3] = _mm512_shuffle_ps(t[k + 1], t[k + 3], 0xEE);
      }
      // gather each column's four lanes (one per group of four rows) across the registers
      for (int j = 0; j < 4; ++j) {
        t[j] = _mm512_shuffle_f32x4(r[j], r[4 + j], 0x88);       // lanes 0, 2 of groups 0, 1
        t[4 + j] = _mm512_shuffle_f32x4(r[j], r[4 + j], 0xDD);   // lanes 1, 3 of groups 0, 1
        t[8 + j] = _mm512_shuffle_f32x4(r[8 + j], r[12 + j], 0x88);   // of groups 2, 3
        t[12 + j] = _mm512_shuffle_f32x4(r[8 + j], r[12 + j], 0xDD);
      }
      float* d = dst + c0 * rows + r0;
      for (int j = 0; j < 4; ++j) {
        _mm512_storeu_ps(d + j * rows, _mm512_shuffle_f32x4(t[j], t[8 + j], 0x88));
        _mm512_storeu_ps(d + (j + 8) * rows, _mm512_shuffle_f32x4(t[j], t[8 + j], 0xDD));
        _mm512_storeu_ps(d + (j + 4) * rows, _mm512_shuffle_f32x4(t[4 + j], t[12 + j], 0x88));
        _mm512_storeu_ps(d + (j + 12) * rows, _mm512_shuffle_f32x4(t[4 + j], t[12 + j], 0xDD));
      }
    }
  transpose_blocks_avx2_(src, ld, dst, rows, 0, rows16, cols16, cols);  // AVX-512 implies AVX2
  transpose_blocks_avx2_(src, ld, dst, rows, rows16, rows, 0, cols);
}
#endif

// dst (cols x rows, row-major) = src (rows x cols, row stride ld)^T: brgemm takes its operands
// untransposed. Data moved, nothing computed: every path gives the same bytes.
static void transpose_into(const float* src, int64_t rows, int64_t cols, int64_t ld, float* dst) {
#if defined(X86_VECTOR_LANES)
  if (cpu_has_avx512) return transpose_blocks_avx512_(src, rows, cols, ld, dst);
  if (cpu_has_avx2) return transpose_blocks_avx2_(src, ld, dst, rows, 0, rows, 0, cols);
#endif
  transpose_part(src, ld, dst, rows, 0, rows, 0, cols);
}

// The transpose through one path, for the tests to hold each to torch's: 0 the loops, 1 AVX2's
// 8 x 8 blocks, 2 AVX-512's 16 x 16 (refused where this CPU or build lacks it).
static at::Tensor transpose_by(const at::Tensor& src, int64_t path) {
  TORCH_CHECK(src.dim() == 2 && src.scalar_type() == at::kFloat && src.stride(1) == 1,
              "transpose_by: a float matrix with contiguous rows");
  const int64_t rows = src.size(0), cols = src.size(1), ld = src.stride(0);
  at::Tensor dst = at::empty({cols, rows}, src.options());
  const float* s = src.data_ptr<float>();
  float* d = dst.data_ptr<float>();
  if (path == 0) {
    transpose_part(s, ld, d, rows, 0, rows, 0, cols);
    return dst;
  }
#if defined(X86_VECTOR_LANES)
  if (path == 1 && cpu_has_avx2) {
    transpose_blocks_avx2_(s, ld, d, rows, 0, rows, 0, cols);
    return dst;
  }
  if (path == 2 && cpu_has_avx512) {
    transpose_blocks_avx512_(s, rows, cols, ld, d);
    return dst;
  }
#endif
  TORCH_CHECK(false, "transpose_by: path ", path, " is not available on this CPU");
}

// tanh's backward (g *= 1 - h^2) and Adam's row update through one path, for the tests to hold
// each to the plain loop's bits: 0 the build's own (SSE2), 1 AVX2, 2 AVX-512 (refused where this
// CPU lacks it). In place on g, or on p, m and v from g with the constants in adam's order.
static void elementwise_by(int64_t path, at::Tensor g, at::Tensor h, at::Tensor p, at::Tensor m, at::Tensor v,
                           std::vector<double> adam_constants) {
  TORCH_CHECK(adam_constants.size() == 6, "elementwise_by: six Adam constants");
  for (const at::Tensor* t : {&g, &h, &p, &m, &v})
    TORCH_CHECK(t->is_contiguous() && t->scalar_type() == at::kFloat && t->numel() == g.numel(),
                "elementwise_by: contiguous float tensors of one size");
  const AdamConstants c = {static_cast<float>(adam_constants[0]), static_cast<float>(adam_constants[1]),
                           static_cast<float>(adam_constants[2]), static_cast<float>(adam_constants[3]),
                           static_cast<float>(adam_constants[4]), static_cast<float>(adam_constants[5])};
  float *gp = g.data_ptr<float>(), *pp = p.data_ptr<float>(), *mp = m.data_ptr<float>(), *vp = v.data_ptr<float>();
  const float* hp = h.data_ptr<float>();
  const int64_t n = g.numel();
  if (path == 0) {
    tanh_backward_loop(gp, hp, n);
    adam_loop(pp, mp, vp, gp, n, c);
    return;
  }
#if defined(X86_VECTOR_LANES)
  if (path == 1 && cpu_has_avx2) {
    tanh_backward_avx2_(gp, hp, n);
    adam_avx2_(pp, mp, vp, gp, n, c);
    return;
  }
  if (path == 2 && cpu_has_avx512) {
    tanh_backward_avx512_(gp, hp, n);
    adam_avx512_(pp, mp, vp, gp, n, c);
    return;
  }
#endif
  TORCH_CHECK(false, "elementwise_by: path ", path, " is not available on this CPU");
}

// y (n x O) = x (n x I) Wt (I x O) + bias, all row-major: one net's layer with the micro-kernels
static void affine_rows(const float* x, int64_t n, int64_t I, const float* Wt, int64_t O,
                        const float* bias, float* y) {
  for (int64_t r = 0; r < n; ++r) std::copy(bias, bias + O, y + r * O);
  matmul(n, O, I, x, I, Wt, O, y, O, true);
}

// One batched layer's forward with the micro-kernels: out (nets, rows, O) = in W^T + b, each net
// its own product (in's batch stride is 0 when every net reads the same observations).
static at::Tensor layer_forward_brgemm(const at::Tensor& in, const at::Tensor& W,
                                       const at::Tensor& bias, std::vector<float>& scratch) {
  const int64_t nets = W.size(0), O = W.size(1), I = W.size(2), rows = in.size(1);
  at::Tensor out = at::empty({nets, rows, O}, in.options());
  scratch.resize(I * O);
  for (int64_t b = 0; b < nets; ++b) {
    transpose_into(W.data_ptr<float>() + b * W.stride(0), O, I, W.stride(1), scratch.data());
    affine_rows(in.data_ptr<float>() + b * in.stride(0), rows, I, scratch.data(), O,
                bias.data_ptr<float>() + b * bias.stride(0), out.data_ptr<float>() + b * rows * O);
  }
  return out;
}

// Returns {loss_pi, loss_v, loss_c, clip_fraction, ok}; when ok is 0 nothing was changed.
// With critics_only, the actor is left alone (neither computed nor its gradient written; its
// rows of act/logp/adv are not read): the critics' regression step of a trust-region base
// (FlatNetworks.critic_gradients + step).
std::vector<double> ppo_step(
    at::Tensor params, at::Tensor grads, at::Tensor exp_avg, at::Tensor exp_avg_sq,
    // per layer, views of the flat tensors: weights (3, out, in), biases (3, 1, out), and the
    // same views of the flat gradient
    const std::vector<at::Tensor>& weights, const std::vector<at::Tensor>& biases,
    const std::vector<at::Tensor>& weight_grads, const std::vector<at::Tensor>& bias_grads,
    int64_t segment, int64_t act_dim, int64_t activation, at::Tensor obs, at::Tensor act,
    at::Tensor logp, at::Tensor adv, at::Tensor ret_r, at::Tensor ret_c, int64_t n_own,
    at::Tensor penalty, at::Tensor actor_mask, double clip, double entropy_coef,
    double max_grad_norm, bool joint_clip, bool l2_in_loss, const std::vector<double>& lr,
    const std::vector<double>& weight_decay, double beta1, double beta2, double eps,
    const std::vector<int64_t>& steps, bool critics_only, int64_t matmul_kind) {
  at::NoGradGuard no_grad;
  const bool brgemm = matmul_kind == MATMUL_BRGEMM;
  TORCH_CHECK(!brgemm || obs.is_contiguous(), "ppo_step: the observations must be contiguous");
  std::vector<float> scratch;
  const int64_t n_layers = static_cast<int64_t>(weights.size());
  const int64_t rows = obs.size(0);      // own samples and the mechanisms' extra ones
  const int64_t critic_rows = ret_r.size(0);  // own samples, or also the extra ones' targets
  const int64_t A = act_dim;
  const int64_t S = segment;
  // the networks computed: all three, or (critics_only) the critics alone, rows 1 and 2 of the
  // batched layers (the actor's forward and backward would be thrown away)
  const int64_t net0 = critics_only ? 1 : 0, nets = 3 - net0;
  const int64_t v_row = (1 - net0) * rows, c_row = (2 - net0) * rows;  // the critics' rows in out
  auto computed = [&](const at::Tensor& t) { return critics_only ? t.narrow(0, 1, 2) : t; };

  // forward: every layer's input (hidden[l]) and the output
  std::vector<at::Tensor> hidden;
  hidden.push_back(obs.unsqueeze(0).expand({nets, rows, obs.size(1)}));
  for (int64_t l = 0; l < n_layers; ++l) {
    at::Tensor pre = brgemm
        ? layer_forward_brgemm(hidden.back(), computed(weights[l]), computed(biases[l]), scratch)
        : at::baddbmm(computed(biases[l]), hidden.back(), computed(weights[l]).transpose(1, 2));
    if (l + 1 < n_layers) {
      activate_(pre, activation);
    }
    hidden.push_back(pre);
  }
  at::Tensor out = hidden.back().contiguous();  // (nets, rows, A)
  hidden.pop_back();

  // the outputs' gradient (nets, rows, A): the actor's mean in row 0 (when computed), the
  // critics' values in column 0 of their rows (their other columns are padding and stay 0)
  at::Tensor grad_out = at::zeros({nets, rows, A}, out.options());
  const float* o_ptr = out.data_ptr<float>();
  float* g_ptr = grad_out.data_ptr<float>();
  const float* act_ptr = act.data_ptr<float>();
  const float* logp_ptr = logp.data_ptr<float>();
  const float* adv_ptr = adv.data_ptr<float>();
  const float* ret_r_ptr = ret_r.data_ptr<float>();
  const float* ret_c_ptr = ret_c.data_ptr<float>();
  float* log_std = params.data_ptr<float>();  // the actor's segment starts with log_std
  std::vector<double> inv_std(A);
  double normalizer = 0.5 * std::log(2.0 * M_PI) * A;
  for (int64_t a = 0; a < A; ++a) {
    inv_std[a] = std::exp(-static_cast<double>(log_std[a]));
    normalizer += log_std[a];
  }
  std::vector<double> z(A), g_logstd(A, 0.0);
  double surrogate = 0.0, clipped = 0.0;
  for (int64_t r = 0; r < (critics_only ? 0 : rows); ++r) {
    double sq = 0.0;
    for (int64_t a = 0; a < A; ++a) {
      z[a] = (act_ptr[r * A + a] - o_ptr[r * A + a]) * inv_std[a];
      sq += z[a] * z[a];
    }
    const double ratio = std::exp(-(logp_ptr[r] + normalizer + 0.5 * sq));
    const double ratio_c = std::min(std::max(ratio, 1.0 - clip), 1.0 + clip);
    const double surr = ratio * adv_ptr[r], surr_c = ratio_c * adv_ptr[r];
    // min() picks the unclipped term (ties count: both terms carry the gradient there)
    const double d_logp = (surr <= surr_c ? surr : 0.0) * (-1.0 / n_own);
    if (r < n_own) {
      surrogate += std::min(surr, surr_c);
      clipped += (ratio_c != ratio);
    }
    for (int64_t a = 0; a < A; ++a) {
      g_ptr[r * A + a] = static_cast<float>(d_logp * z[a] * inv_std[a]);
      g_logstd[a] += d_logp * (z[a] * z[a] - 1.0);
    }
  }
  double loss_v = 0.0, loss_c = 0.0;
  for (int64_t r = 0; r < critic_rows; ++r) {
    const double err_v = o_ptr[(v_row + r) * A] - ret_r_ptr[r];
    const double err_c = o_ptr[(c_row + r) * A] - ret_c_ptr[r];
    loss_v += err_v * err_v;
    loss_c += err_c * err_c;
    g_ptr[(v_row + r) * A] = static_cast<float>(2.0 * err_v / critic_rows);
    g_ptr[(c_row + r) * A] = static_cast<float>(2.0 * err_c / critic_rows);
  }

  // backward through the layers into the flat gradient
  at::Tensor go = grad_out;
  for (int64_t l = n_layers - 1; l >= 0; --l) {
    const at::Tensor W = computed(weights[l]);
    const int64_t O = W.size(1), I = W.size(2);
    if (brgemm) {  // each net's dW (O, I) = go^T h, written straight into the flat gradient
      at::Tensor wg = computed(weight_grads[l]);
      const float* h = hidden[l].data_ptr<float>();
      const int64_t h_stride = hidden[l].stride(0);  // 0 for the shared observations
      scratch.resize(O * rows);
      for (int64_t b = 0; b < nets; ++b) {
        transpose_into(go.data_ptr<float>() + b * rows * O, rows, O, O, scratch.data());
        matmul(O, I, rows, scratch.data(), rows, h + b * h_stride, I,
               wg.data_ptr<float>() + b * wg.stride(0), wg.stride(1), false);
      }
    } else {
      computed(weight_grads[l]).copy_(at::bmm(go.transpose(1, 2), hidden[l]));
    }
    at::Tensor bias_grad = computed(bias_grads[l]);
    at::sum_out(bias_grad, go, {1}, true);
    if (l > 0) {
      if (brgemm) {  // each net's input gradient (rows, I) = go W
        at::Tensor g_in = at::empty({nets, rows, I}, go.options());
        for (int64_t b = 0; b < nets; ++b)
          matmul(rows, I, O, go.data_ptr<float>() + b * rows * O, O,
                 W.data_ptr<float>() + b * W.stride(0), W.stride(1),
                 g_in.data_ptr<float>() + b * rows * I, I, false);
        go = g_in;
      } else {
        go = at::bmm(go, W);
      }
      const float* h = hidden[l].data_ptr<float>();  // contiguous: made by the forward
      float* gp = go.data_ptr<float>();
      const int64_t count = go.numel();
      if (activation != RELU) {  // tanh' = 1 - tanh^2, of either tanh
        tanh_backward(gp, h, count);
      } else {
        for (int64_t k = 0; k < count; ++k) if (h[k] <= 0.0f) gp[k] = 0.0f;
      }
    }
  }
  float* grad = grads.data_ptr<float>();
  if (!critics_only) {
    for (int64_t a = 0; a < A; ++a) grad[a] = static_cast<float>(g_logstd[a] - entropy_coef);
  }
  if (!critics_only && penalty.defined() && penalty.numel() == S) {  // a closed-form actor term
    const float* pen = penalty.data_ptr<float>();
    for (int64_t j = 0; j < S; ++j) grad[j] += pen[j];
  }
  if (!critics_only && actor_mask.defined() && actor_mask.numel() == S) {  // frozen actor entries
    const float* mask = actor_mask.data_ptr<float>();
    for (int64_t j = 0; j < S; ++j) grad[j] *= mask[j];
  }

  double loss_pi = critics_only ? 0.0 : -surrogate / n_own;
  if (entropy_coef != 0.0 && !critics_only) {
    double entropy = 0.0;
    for (int64_t a = 0; a < A; ++a) entropy += log_std[a] + 0.5 * (1.0 + std::log(2.0 * M_PI));
    loss_pi -= entropy_coef * entropy;
  }
  std::vector<double> result = {loss_pi, loss_v / critic_rows, loss_c / critic_rows,
                                clipped / n_own, 1.0};

  // the finite check, then clipping and Adam (torch's formula, L2 weight decay per row)
  const int64_t first = critics_only ? 1 : 0;  // the rows stepped: 0 actor, 1-2 critics
  const float* p_in = params.data_ptr<float>();
  if (l2_in_loss) {  // the L2 term's gradient joins the data's before the clip; Adam adds none
    for (int64_t row = 1; row < 3; ++row) {  // the critics' rows: the actor has no L2 term
      const float wd = static_cast<float>(weight_decay[row]);
      for (int64_t j = row * S; j < (row + 1) * S; ++j) grad[j] += wd * p_in[j];
    }
  }
  double norms[3] = {0.0, 0.0, 0.0};
  bool finite = std::isfinite(loss_pi) && std::isfinite(loss_v) && std::isfinite(loss_c);
  for (int64_t row = first; row < 3; ++row) {
    const double total = sum_of_squares(grad + row * S, S);
    finite = finite && std::isfinite(total);
    norms[row] = total;
  }
  if (!finite) {
    result[4] = 0.0;
    return result;
  }
  double scale[3];
  const double joint = std::sqrt(norms[0] + norms[1] + norms[2]);
  for (int64_t row = first; row < 3; ++row) {
    const double norm = joint_clip ? joint : std::sqrt(norms[row]);
    scale[row] = std::min(max_grad_norm / (norm + 1e-6), 1.0);
  }
  float* p = params.data_ptr<float>();
  float* m = exp_avg.data_ptr<float>();
  float* v = exp_avg_sq.data_ptr<float>();
  for (int64_t row = first; row < 3; ++row) {
    const double t = static_cast<double>(steps[row] + 1);
    const double bc1 = 1.0 - std::pow(beta1, t);
    const double bc2_sqrt = std::sqrt(1.0 - std::pow(beta2, t));
    const float step_size = static_cast<float>(lr[row] * bc2_sqrt / bc1);
    const float eps_hat = static_cast<float>(eps * bc2_sqrt);
    const AdamConstants c = {step_size, eps_hat, static_cast<float>(scale[row]),
                             l2_in_loss ? 0.0f : static_cast<float>(weight_decay[row]),
                             static_cast<float>(1.0 - beta1), static_cast<float>(1.0 - beta2)};
    adam(p + row * S, m + row * S, v + row * S, grad + row * S, S, c);
  }
  return result;
}

// ppo_step with what stays for a learner's life bound once (the flat buffers, the layers' views,
// the optimiser's constants): a minibatch then passes its samples and what moves (the learning
// rates, the step counts), so pybind converts a dozen arguments a call instead of forty-odd
// (four lists of views among them), and the losses come back as the float tensor the eager
// step gives (each double rounded to float, as torch.tensor does), with the step's success.
struct MinibatchStep {
  at::Tensor params, grads, exp_avg, exp_avg_sq;
  std::vector<at::Tensor> weights, biases, weight_grads, bias_grads;
  int64_t segment, act_dim, activation;
  double max_grad_norm;
  bool joint_clip, l2_in_loss;
  std::vector<double> weight_decay;
  double beta1, beta2, eps;
  int64_t matmul_kind;

  std::tuple<at::Tensor, bool> step(const at::Tensor& obs, const at::Tensor& act, const at::Tensor& logp,
                                    const at::Tensor& adv, const at::Tensor& ret_r, const at::Tensor& ret_c,
                                    int64_t n_own, const at::Tensor& penalty, const at::Tensor& actor_mask,
                                    double clip, double entropy_coef, const std::vector<double>& lr,
                                    const std::vector<int64_t>& steps, bool critics_only) const {
    const std::vector<double> result = ppo_step(
        params, grads, exp_avg, exp_avg_sq, weights, biases, weight_grads, bias_grads, segment, act_dim,
        activation, obs.contiguous(), act.contiguous(), logp.contiguous(), adv.contiguous(), ret_r.contiguous(),
        ret_c.contiguous(), n_own, penalty.contiguous(), actor_mask, clip, entropy_coef, max_grad_norm,
        joint_clip, l2_in_loss, lr, weight_decay, beta1, beta2, eps, steps, critics_only, matmul_kind);
    at::Tensor losses = at::empty({4}, at::TensorOptions().dtype(at::kFloat));
    float* out = losses.data_ptr<float>();
    for (int64_t k = 0; k < 4; ++k) out[k] = static_cast<float>(result[k]);
    return {losses, result[4] == 1.0};
  }
};

// The three networks' outputs (3, rows, A) for a batch of observations: actor means in row 0,
// the critics' values in column 0 of rows 1 and 2.
at::Tensor forward(std::vector<at::Tensor> weights, std::vector<at::Tensor> biases, at::Tensor obs,
                   int64_t activation) {
  at::NoGradGuard no_grad;
  const int64_t n_layers = static_cast<int64_t>(weights.size());
  at::Tensor h = obs.unsqueeze(0).expand({3, obs.size(0), obs.size(1)});
  for (int64_t l = 0; l < n_layers; ++l) {
    h = at::baddbmm(biases[l], h, weights[l].transpose(1, 2));
    if (l + 1 < n_layers) {
      activate_(h, activation);
    }
  }
  return h;
}

// The actor's means (rows, A) for a large batch of observations (PPO's KL check over the epoch's
// batch), through the micro-kernels: each layer's weights transposed once, then the rows in
// blocks of 128 (one generated kernel per layer serves every block but the last).
at::Tensor actor_means(std::vector<at::Tensor> weights, std::vector<at::Tensor> biases, at::Tensor obs,
                       int64_t activation) {
  at::NoGradGuard no_grad;
  obs = obs.contiguous();
  const int64_t n_layers = static_cast<int64_t>(weights.size()), rows = obs.size(0);
  std::vector<std::vector<float>> transposed(n_layers);
  int64_t widest = obs.size(1);
  for (int64_t l = 0; l < n_layers; ++l) {
    const at::Tensor& W = weights[l];  // (3, O, I): row 0 is the actor's
    transposed[l].resize(W.size(1) * W.size(2));
    transpose_into(W.data_ptr<float>(), W.size(1), W.size(2), W.stride(1), transposed[l].data());
    widest = std::max(widest, W.size(1));
  }
  const int64_t A = weights.back().size(1);
  at::Tensor means = at::empty({rows, A}, obs.options());
  constexpr int64_t block = 128;
  at::Tensor buffers = at::empty({2, block, widest}, obs.options());
  for (int64_t r0 = 0; r0 < rows; r0 += block) {
    const int64_t n = std::min(block, rows - r0);
    const float* x = obs.data_ptr<float>() + r0 * obs.size(1);
    int64_t in_width = obs.size(1);
    for (int64_t l = 0; l < n_layers; ++l) {
      const int64_t O = weights[l].size(1);
      const bool last = l + 1 == n_layers;
      float* y = last ? means.data_ptr<float>() + r0 * A : buffers[l % 2].data_ptr<float>();
      // biases[l] row 0: the actor's
      affine_rows(x, n, in_width, transposed[l].data(), O, biases[l].data_ptr<float>(), y);
      if (!last) {
        at::Tensor h = buffers[l % 2].view(-1).narrow(0, 0, n * O);
        activate_(h, activation);
      }
      x = y;
      in_width = O;
    }
  }
  return means;
}

// y (rows x O) += x (rows x I) Wt (I x O) over the whole WIDTH-wide blocks of output columns
// from o on, WIDTH outputs in one vector: each lane adds x[i] * w in input order (a multiply,
// then an add: the scalar loop's operations), four rows at a time for four independent chains.
// Leaves o at the first column it did not do.
#define AFFINE_ROW_STEP(P, acc, x, I, r, i, w)                                                \
  acc = P##_add_ps(acc, P##_mul_ps(P##_set1_ps(x[(r) * I + i]), w))
#define AFFINE_LANES(x, rows, I, wt, O, y, o, WIDTH, V, P)                                    \
  for (; o + WIDTH <= O; o += WIDTH) {                                                        \
    int64_t r = 0;                                                                            \
    for (; r + 4 <= rows; r += 4) {                                                           \
      V a0 = P##_loadu_ps(y + r * O + o), a1 = P##_loadu_ps(y + (r + 1) * O + o);             \
      V a2 = P##_loadu_ps(y + (r + 2) * O + o), a3 = P##_loadu_ps(y + (r + 3) * O + o);       \
      for (int64_t i = 0; i < I; ++i) {                                                       \
        const V w = P##_loadu_ps(wt + i * O + o);                                             \
        AFFINE_ROW_STEP(P, a0, x, I, r, i, w); AFFINE_ROW_STEP(P, a1, x, I, r + 1, i, w);     \
        AFFINE_ROW_STEP(P, a2, x, I, r + 2, i, w); AFFINE_ROW_STEP(P, a3, x, I, r + 3, i, w); \
      }                                                                                       \
      P##_storeu_ps(y + r * O + o, a0); P##_storeu_ps(y + (r + 1) * O + o, a1);               \
      P##_storeu_ps(y + (r + 2) * O + o, a2); P##_storeu_ps(y + (r + 3) * O + o, a3);         \
    }                                                                                         \
    for (; r < rows; ++r) {                                                                   \
      V a0 = P##_loadu_ps(y + r * O + o);                                                     \
      for (int64_t i = 0; i < I; ++i) {                                                       \
        const V w = P##_loadu_ps(wt + i * O + o);                                             \
        AFFINE_ROW_STEP(P, a0, x, I, r, i, w);                                                \
      }                                                                                       \
      P##_storeu_ps(y + r * O + o, a0);                                                       \
    }                                                                                         \
  }

#if defined(X86_VECTOR_LANES)
__attribute__((target("avx512f"))) static int64_t affine_avx512_(const float* x, int64_t rows, int64_t I,
                                                                 const float* wt, int64_t O, float* y, int64_t o) {
  AFFINE_LANES(x, rows, I, wt, O, y, o, 16, __m512, _mm512);
  return o;
}
__attribute__((target("avx2"))) static int64_t affine_avx2_(const float* x, int64_t rows, int64_t I,
                                                            const float* wt, int64_t O, float* y, int64_t o) {
  AFFINE_LANES(x, rows, I, wt, O, y, o, 8, __m256, _mm256);
  return o;
}
#endif

// The three networks' forward for a few rows (rollout inference) as plain loops: each layer's
// weights transposed once to (in, out), then for every row the output starts at the bias and adds
// x[i] * Wt[i, :] for i in input order, so each output's sum runs in input order in its own lane
// and every vector width gives the same bits (no contractions: the build has -ffp-contract=off).
// At these sizes (a few rows, 8-128 wide) ATen's six calls cost several times the arithmetic.
// Built once per collect by the rollout stepper (the weights do not change within one); the
// calls' fallback (policy_step without a stepper, rare) builds one per call.
struct PlainForward {
  std::vector<std::vector<float>> weights_t, biases;  // per layer: (3, in, out) and (3, out)
  std::vector<int64_t> in, out;

  PlainForward(const std::vector<at::Tensor>& weights, const std::vector<at::Tensor>& bias_views) {
    for (size_t l = 0; l < weights.size(); ++l) {
      const at::Tensor& W = weights[l];  // (3, O, I) views into the flat parameters
      const int64_t O = W.size(1), I = W.size(2);
      std::vector<float> wt(3 * I * O), b(3 * O);
      for (int64_t net = 0; net < 3; ++net) {
        transpose_into(W.data_ptr<float>() + net * W.stride(0), O, I, W.stride(1), wt.data() + net * I * O);
        const float* src = bias_views[l].data_ptr<float>() + net * bias_views[l].stride(0);
        std::copy(src, src + O, b.data() + net * O);
      }
      weights_t.push_back(std::move(wt));
      biases.push_back(std::move(b));
      in.push_back(I);
      out.push_back(O);
    }
  }

  // y (rows x O) = bias + x (rows x I) Wt (I x O), each sum in input order
  static void affine(const float* x, int64_t rows, int64_t I, const float* wt, int64_t O,
                     const float* bias, float* y) {
    for (int64_t r = 0; r < rows; ++r) std::copy(bias, bias + O, y + r * O);
    int64_t o = 0;
#if defined(X86_VECTOR_LANES)
    if (cpu_has_avx512) o = affine_avx512_(x, rows, I, wt, O, y, o);
    if (cpu_has_avx2) o = affine_avx2_(x, rows, I, wt, O, y, o);
#endif
#if defined(__SSE2__)
    AFFINE_LANES(x, rows, I, wt, O, y, o, 4, __m128, _mm);
#endif
    for (; o < O; ++o)
      for (int64_t r = 0; r < rows; ++r) {
        float acc = y[r * O + o];
        for (int64_t i = 0; i < I; ++i) acc = acc + x[r * I + i] * wt[i * O + o];
        y[r * O + o] = acc;
      }
  }

  // The outputs (3, rows, A) as forward() lays them out (actor means in row 0, each critic's
  // value in column 0 of its rows), in this object's own scratch (no tensor per step: at one
  // row ATen's narrow, select and empty cost more than the arithmetic).
  const float* run(const float* obs, int64_t rows, int64_t activation) {
    const int64_t layers = static_cast<int64_t>(in.size());
    const float* x = obs;  // every net reads the same rows
    int64_t x_net_stride = 0;
    for (int64_t l = 0; l < layers; ++l) {
      const int64_t I = in[l], O = out[l];
      std::vector<float>& y_buffer = l + 1 == layers ? result : hidden[l % 2];
      y_buffer.resize(3 * rows * O);
      float* y = y_buffer.data();
      for (int64_t net = 0; net < 3; ++net)
        affine(x + net * x_net_stride, rows, I, weights_t[l].data() + net * I * O, O,
               biases[l].data() + net * O, y + net * rows * O);
      if (l + 1 < layers) activate_ptr_(y, 3 * rows * O, activation);
      x = y;
      x_net_stride = rows * O;
    }
    return result.data();
  }

 private:
  std::vector<float> hidden[2], result;
};

// One rollout step's policy work, in one (rows, 2A + 3) tensor (one tensor to hand back to
// Python instead of five): columns [0, A) the actions mean + std * noise, [A, 2A) the mean, 2A
// the log-probability (z is the noise itself), 2A + 1 and 2A + 2 both critics' values. The
// noise is drawn here from torch's default generator, the same draws as torch.randn(rows, A).
// Under MATMUL_BRGEMM the forward is PlainForward's (plain, a stepper's own, or one built here).
static at::Tensor policy_step_with(const std::vector<at::Tensor>& weights, const std::vector<at::Tensor>& biases,
                                   const at::Tensor& log_std, const at::Tensor& obs, int64_t activation,
                                   PlainForward* plain) {
  at::NoGradGuard no_grad;
  const int64_t rows = obs.size(0), A = log_std.size(0), width = 2 * A + 3;
  at::Tensor out;  // (3, rows, A)
  const float* mu = nullptr;
  if (plain) {  // the loops read raw rows: the checks baddbmm made
    TORCH_CHECK(obs.dim() == 2 && obs.is_contiguous() && obs.scalar_type() == at::kFloat &&
                    obs.size(1) == plain->in[0],
                "policy_step: observations must be a contiguous float (rows, ", plain->in[0], ") tensor");
    mu = plain->run(obs.data_ptr<float>(), rows, activation);
  } else {
    out = forward(weights, biases, obs, activation).contiguous();
    mu = out.data_ptr<float>();
  }
  at::Tensor noise = at::randn({rows, A}, obs.options());
  at::Tensor packed = at::empty({rows, width}, obs.options());
  const float* ls = log_std.data_ptr<float>();
  const float* nz = noise.data_ptr<float>();
  const float* v_r = mu + rows * A;
  const float* v_c = v_r + rows * A;
  float* p = packed.data_ptr<float>();
  double normalizer = 0.5 * std::log(2.0 * M_PI) * A;
  std::vector<float> std_dev(A);
  for (int64_t a = 0; a < A; ++a) {
    std_dev[a] = std::exp(ls[a]);
    normalizer += ls[a];
  }
  for (int64_t r = 0; r < rows; ++r) {
    float* row = p + r * width;
    double sq = 0.0;
    for (int64_t a = 0; a < A; ++a) {
      const float e = nz[r * A + a];
      row[a] = mu[r * A + a] + std_dev[a] * e;
      row[A + a] = mu[r * A + a];
      sq += static_cast<double>(e) * e;
    }
    row[2 * A] = static_cast<float>(-0.5 * sq - normalizer);
    row[2 * A + 1] = v_r[r * A];  // a critic's value is column 0 of its padded output
    row[2 * A + 2] = v_c[r * A];
  }
  return packed;
}

at::Tensor policy_step(std::vector<at::Tensor> weights, std::vector<at::Tensor> biases,
                       at::Tensor log_std, at::Tensor obs, int64_t activation, int64_t matmul) {
  if (matmul == MATMUL_BRGEMM) {
    PlainForward plain(weights, biases);
    return policy_step_with(weights, biases, log_std, obs.contiguous(), activation, &plain);
  }
  return policy_step_with(weights, biases, log_std, obs, activation, nullptr);
}

// A rollout step of the vector env's copies, one call instead of a dozen NumPy and torch calls:
// the env's observations (float64) into the buffer as given and normalised as RunningNormalizer
// does it (its running statistics first updated with the stepping copies' rows when learning:
// the same double operations in the same order, no contractions; NumPy's sums down the rows
// are sequential from 0.0 where a row has two or more entries), then policy_step's work on all
// rows, its columns written into the buffer's row t. The normaliser's mean and variance are
// updated in place; its count is kept here for the caller to read back.
struct RolloutStepper {
  std::vector<at::Tensor> weights, biases;
  at::Tensor log_std;
  int64_t activation;
  at::Tensor env_obs;         // (N, D) float64: the vector env's current observations
  bool normalize;             // false: the observations only cast to float
  at::Tensor mean, var;       // (D,) float64, the normaliser's (used when normalize)
  double count, eps, clip;    // clip NaN: not clipped
  bool learning;              // update the normaliser's statistics before normalising
  at::Tensor obs, raw_obs, act, act_mean, logp, value_r, value_c;  // the buffer's arrays
  at::Tensor rows;            // (N, D) float32: the forward's input, its own aligned allocation as
                              // the calls' fresh array was (not a view into the buffer's rows)
  std::vector<double> scale;  // (D,) sqrt(var + eps), once per step as NumPy computes it
  std::shared_ptr<PlainForward> plain;  // rollout inference's loops (MATMUL_BRGEMM), else null

  // RunningNormalizer.update with the first n rows
  void update(const double* x, int64_t n, int64_t D) {
    double* m = mean.data_ptr<double>();
    double* v = var.data_ptr<double>();
    const double total = count + static_cast<double>(n);
    if (n == 1) {
      for (int64_t i = 0; i < D; ++i) {
        const double delta = x[i] - m[i];
        m[i] = m[i] + delta / total;
        v[i] = (v[i] * count + delta * delta * count / total) / total;
      }
    } else {
      const double rows_n = static_cast<double>(n);
      for (int64_t i = 0; i < D; ++i) {
        double sum = 0.0;  // batch.mean(0)
        for (int64_t r = 0; r < n; ++r) {
          sum = sum + x[r * D + i];
        }
        const double b_mean = sum / rows_n;
        double squares = 0.0;  // batch.var(0)
        for (int64_t r = 0; r < n; ++r) {
          const double dev = x[r * D + i] - b_mean;
          squares = squares + dev * dev;
        }
        const double b_var = squares / rows_n;
        const double delta = b_mean - m[i];
        m[i] = m[i] + delta * rows_n / total;
        v[i] = (v[i] * count + b_var * rows_n + delta * delta * count * rows_n / total) / total;
      }
    }
    count = total;
  }

  void step(int64_t t, int64_t n) {
    const int64_t N = env_obs.size(0), D = env_obs.size(1), A = log_std.size(0);
    const double* x = env_obs.data_ptr<double>();
    float* in = rows.data_ptr<float>();
    float* raw = raw_obs.data_ptr<float>() + t * N * D;
    for (int64_t i = 0; i < n * D; ++i) {  // the stepping copies' rows as the env gave them
      raw[i] = static_cast<float>(x[i]);
    }
    if (normalize) {
      if (learning) {
        update(x, n, D);
      }
      const double* m = mean.data_ptr<double>();
      const double* v = var.data_ptr<double>();
      scale.resize(D);
      for (int64_t i = 0; i < D; ++i) {
        scale[i] = std::sqrt(v[i] + eps);
      }
      for (int64_t r = 0; r < N; ++r) {
        for (int64_t i = 0; i < D; ++i) {  // RunningNormalizer.__call__ (np.clip keeps a NaN)
          double y = (x[r * D + i] - m[i]) / scale[i];
          if (!std::isnan(clip)) {
            y = y < -clip ? -clip : y;
            y = y > clip ? clip : y;
          }
          in[r * D + i] = static_cast<float>(y);
        }
      }
    } else {
      for (int64_t i = 0; i < N * D; ++i) {
        in[i] = static_cast<float>(x[i]);
      }
    }
    std::copy(in, in + N * D, obs.data_ptr<float>() + t * N * D);
    const at::Tensor packed = policy_step_with(weights, biases, log_std, rows, activation, plain.get());
    const float* p = packed.data_ptr<float>();
    const int64_t width = 2 * A + 3;
    float *a_out = act.data_ptr<float>() + t * N * A, *mean_out = act_mean.data_ptr<float>() + t * N * A;
    float *logp_out = logp.data_ptr<float>() + t * N, *vr_out = value_r.data_ptr<float>() + t * N;
    float* vc_out = value_c.data_ptr<float>() + t * N;
    for (int64_t r = 0; r < N; ++r) {
      const float* row = p + r * width;
      std::copy(row, row + A, a_out + r * A);
      std::copy(row + A, row + 2 * A, mean_out + r * A);
      logp_out[r] = row[2 * A];
      vr_out[r] = row[2 * A + 1];
      vc_out[r] = row[2 * A + 2];
    }
  }
};

PYBIND11_MODULE(TORCH_EXTENSION_NAME, m) {
  m.def("sum_of_squares", &sum_of_squares_of, "the gradient norm's sum of squares (its lanes' order)");
  py::class_<MinibatchStep>(m, "MinibatchStep")
      .def(py::init<at::Tensor, at::Tensor, at::Tensor, at::Tensor, std::vector<at::Tensor>, std::vector<at::Tensor>,
                    std::vector<at::Tensor>, std::vector<at::Tensor>, int64_t, int64_t, int64_t, double, bool, bool,
                    std::vector<double>, double, double, double, int64_t>())
      .def("step", &MinibatchStep::step, "safecrl's fused PPO minibatch step (see fused.py)");
  m.def("forward", &forward, "the three networks' outputs for a batch of observations");
  m.def("policy_step", &policy_step, "a rollout step's actions, log-probs and values");
  m.def("transpose_by", &transpose_by, "the products' transpose through one path (for the tests)");
  m.def("elementwise_by", &elementwise_by, "tanh's backward, then Adam, through one path (for the tests)");
  m.def("actor_means", &actor_means, "the actor's means for a large batch (the micro-kernels)");
  py::class_<RolloutStepper>(m, "RolloutStepper")
      .def(py::init([](std::vector<at::Tensor> weights, std::vector<at::Tensor> biases, at::Tensor log_std,
                       int64_t activation, int64_t matmul, at::Tensor env_obs, bool normalize, at::Tensor mean,
                       at::Tensor var, double count, double eps, double clip, bool learning, at::Tensor obs,
                       at::Tensor raw_obs, at::Tensor act, at::Tensor act_mean, at::Tensor logp,
                       at::Tensor value_r, at::Tensor value_c) {
        std::shared_ptr<PlainForward> plain;
        if (matmul == MATMUL_BRGEMM) plain = std::make_shared<PlainForward>(weights, biases);
        return RolloutStepper{weights, biases, log_std, activation, env_obs, normalize, mean, var, count,
                              eps, clip, learning, obs, raw_obs, act, act_mean, logp, value_r, value_c,
                              at::empty({env_obs.size(0), env_obs.size(1)}, obs.options()), {}, plain};
      }))
      .def("step", &RolloutStepper::step, "row t of the rollout: the first n copies step")
      .def_readonly("count", &RolloutStepper::count);
}
