/* Rollout driver for SIMD lanes (hand-written; see toolbox/codegen/lanes.py).
 *
 * toolbox/codegen/lanes.py writes "lanes.c": the step and the final outputs of a closed loop
 * as lane_step(arg, res) and lane_final(arg, res), and the step's parameter-only
 * values as lane_prepare(arg, res) (toolbox/codegen/hoisting.py), every value a vector of
 * LANES doubles (one lane per run), one statement per instruction of CasADi's instruction
 * list. The step and the final outputs read the parameters p and those values h as one
 * vector [p; h], computed once per call.
 * This loop calls the step once per step for LANES runs at once, like rollout_driver.c does
 * for one; with a reduction it keeps a sweep's figures instead of the samples, and
 * lanes_spectra sums the controls' Welch power. States and outputs are lane-minor: nonzero i
 * of lane l at [i * LANES + l].
 */
#include <math.h>

#include "lanes_config.h" /* LANES and the instruction set */

/* The lanes as GCC vector types: vd holds one double per lane, vl the same bits as integers
 * (a comparison of two vd gives a vl of -1 where it holds, 0 elsewhere). No intrinsics header:
 * parsing <immintrin.h> took a third of a build, and these types are what its __m256d and
 * __m512d are (the same registers, so libmvec takes and returns them). */
typedef double vd __attribute__((vector_size(8 * LANES)));
typedef long long vl __attribute__((vector_size(8 * LANES)));
#define LANE_ZERO ((vd){0})
#define LANE_ABS (((vl){0}) + 0x7fffffffffffffffLL) /* every bit but the sign */

/* glibc's vector math (libmvec): LANES doubles a call. */
#if defined(LANE_MVEC_AVX512)
#define MVEC(name) _ZGVeN8##name
#else
#define MVEC(name) _ZGVdN4##name
#endif
vd MVEC(v_exp)(vd);
vd MVEC(v_sin)(vd);
vd MVEC(v_cos)(vd);
vd MVEC(v_tanh)(vd);
vd MVEC(v_log)(vd);
vd MVEC(vv_pow)(vd, vd);
vd MVEC(vv_atan2)(vd, vd);

/* C's sqrt, floor and ceil, a lane at a time: correctly rounded, so the same bits as one
 * vector instruction (which the compiler makes of the sqrt). */
static inline vd lane_sqrt(vd a) {
  vd r;
  for (int l = 0; l < LANES; l++) r[l] = __builtin_sqrt(a[l]);
  return r;
}
static inline vd lane_floor(vd a) {
  vd r;
  for (int l = 0; l < LANES; l++) r[l] = __builtin_floor(a[l]);
  return r;
}
static inline vd lane_ceil(vd a) {
  vd r;
  for (int l = 0; l < LANES; l++) r[l] = __builtin_ceil(a[l]);
  return r;
}

/* C's 1 or 0 of a comparison (scalar C writes a < b as 1. or 0.). */
static inline vd lane_truth(vl m) { return (vd)(m & (vl)(LANE_ZERO + 1.0)); }
/* a where m holds, b elsewhere. */
static inline vd lane_select(vl m, vd a, vd b) { return (vd)(((vl)a & m) | ((vl)b & ~m)); }
/* CasADi's sign: -1, 1, or the value itself (0, -0, NaN). */
static inline vd lane_sign(vd a) {
  vl neg = a < LANE_ZERO, pos = a > LANE_ZERO;
  return (vd)(((vl)(LANE_ZERO - 1.0) & neg) | ((vl)(LANE_ZERO + 1.0) & pos) | ((vl)a & ~(neg | pos)));
}

/* a * b + c, rounded once, a lane at a time (one vector instruction, as lane_sqrt's). */
static inline vd lane_fma(vd a, vd b, vd c) {
  vd r;
  for (int l = 0; l < LANES; l++) r[l] = __builtin_fma(a[l], b[l], c[l]);
  return r;
}

/* pow(a, c) for a constant c, finite and not a whole number (|s|^0.6 of a terminal surface):
 * exp(c ln a) with c ln a in double-double, so the error does not grow with |c ln a| as that of
 * exp(c * log(a)) does (to 25 ulp at 1e-9). a = 2^e m with m in [sqrt(1/2), sqrt(2)): c e ln 2
 * exact to 2^-100 (FMA remainders, ln 2 in two parts), c ln m small, so its rounding is too.
 * What is left is log's error on ln m, times c: within 3 + |c| / 2 ulp of pow (lanes.py), in
 * 0.8 of the time of libmvec's pow. A vector with a lane not a positive normal number takes
 * pow itself, for its zeros, infinities, NaNs and subnormals. */
static inline vd lane_pow_fraction(vd a, vd c) {
  const vl normal = (a >= LANE_ZERO + 0x1p-1022) & (a < LANE_ZERO + INFINITY);
  for (int l = 0; l < LANES; l++)
    if (!normal[l]) return MVEC(vv_pow)(a, c);
  const vl bits = (vl)a;
  vd m = (vd)((bits & 0x000fffffffffffffLL) | 0x3ff0000000000000LL); /* in [1, 2) */
  const vl high = m > LANE_ZERO + 0x1.6a09e667f3bcdp+0;                 /* -1 where m > sqrt 2 */
  m = lane_select(high, m * 0.5, m);
  /* e + 1023, a whole number below 2^52, as a double by its bits: 2^52 + e + 1023. */
  const vd e = (vd)(((bits >> 52) - high) | 0x4330000000000000LL) - (0x1p52 + 1023.0);
  const vd ln2 = LANE_ZERO + 0x1.62e42fefa39efp-1, ln2_low = LANE_ZERO + 0x1.abc9e3b39803fp-56;
  const vd ce = c * e, ce_low = lane_fma(c, e, -ce);
  const vd y1 = ce * ln2, y1_low = lane_fma(ce, ln2, -y1);
  const vd ln_m = MVEC(v_log)(m);
  const vd y2 = c * ln_m, y2_low = lane_fma(c, ln_m, -y2);
  const vd y = y1 + y2, y2_part = y - y1; /* y1 + y2 = y + its exact remainder (two-sum) */
  const vd y_low = ((y1 - (y - y2_part)) + (y2 - y2_part)) +
                   (y1_low + y2_low + ce * ln2_low + ce_low * ln2);
  const vd r = MVEC(v_exp)(y);
  return r + r * y_low;
}

#include "lanes.c"

#if defined(__GNUC__)
#define LANES_EXPORT __attribute__((visibility("default")))
#else
#define LANES_EXPORT
#endif

/* What lanes_loop reduces each run to when it is given a reduction (the sweep's figures,
 * toolbox/codegen/lanes.py's LaneReduction): spec holds the joints n and the first rows of u,
 * of P (p_size rows) and of the singularity measure in y; bounds (4, LANES) each lane's own two
 * error windows as [start, stop) kept-sample indices (slot 2w the start of window w, 2w + 1
 * its stop): each run has its own, since its disturbance onset may be its own. Per lane, acc
 * holds (slot i of lane l at [i * LANES + l]):
 *   0      the first kept sample that is not valid (a state or u not finite, or the measure
 *          below tol, NaN included), or the number of kept samples if none is;
 *   1 + 2w the largest |theta_j - theta_d_j| over the valid samples of window w (-1: none);
 *   2 + 2w the largest |P - P_d|^2 there (-1: none);
 *   5 + j  the total variation of u_j over the valid samples.
 * Every kept sample's u is stored in us (kept, n, LANES), for the spectra. */
enum { SPEC_N, SPEC_U, SPEC_P, SPEC_P_SIZE, SPEC_MARGIN };

static double larger(double a, double b) { return (b > a || b != b) ? b : a; } /* NaN wins */

static void reduce_sample(const long long* spec, const long long* bounds, double tol,
                          const double* theta_d, const double* p_d, long long s, long long nx,
                          const double* x, const double* y, double* acc, double* us) {
  long long n = spec[SPEC_N], pz = spec[SPEC_P_SIZE], i, j, w, l;
  for (j = 0; j < n; ++j)
    for (l = 0; l < LANES; ++l) us[(s * n + j) * LANES + l] = y[(spec[SPEC_U] + j) * LANES + l];
  for (l = 0; l < LANES; ++l) {
    double e = 0, ee = 0;
    int ok = y[spec[SPEC_MARGIN] * LANES + l] >= tol;
    if (acc[l] <= s) continue; /* no longer valid */
    for (i = 0; i < nx; ++i) ok &= isfinite(x[i * LANES + l]);
    for (j = 0; j < n; ++j) ok &= isfinite(y[(spec[SPEC_U] + j) * LANES + l]);
    if (!ok) {
      acc[l] = (double)s;
      continue;
    }
    for (j = 0; j < n; ++j) e = larger(e, fabs(x[j * LANES + l] - theta_d[s * n + j]));
    for (i = 0; i < pz; ++i) {
      double d = y[(spec[SPEC_P] + i) * LANES + l] - p_d[s * pz + i];
      ee += d * d;
    }
    for (w = 0; w < 2; ++w)
      if (bounds[2 * w * LANES + l] <= s && s < bounds[(2 * w + 1) * LANES + l]) {
        acc[(1 + 2 * w) * LANES + l] = larger(acc[(1 + 2 * w) * LANES + l], e);
        acc[(2 + 2 * w) * LANES + l] = larger(acc[(2 + 2 * w) * LANES + l], ee);
      }
    if (s > 0)
      for (j = 0; j < n; ++j)
        acc[(5 + j) * LANES + l] += fabs(us[(s * n + j) * LANES + l] - us[((s - 1) * n + j) * LANES + l]);
  }
}

LANES_EXPORT int lanes_loop(const double* x0, const double* p, const double* times,
                            const double* ref, const double* ref_end, long long steps,
                            long long nx, long long ny, long long nr, long long np,
                            long long every, double* xs, double* ys, double* scratch,
                            const long long* spec, const long long* bounds,
                            double tol, const double* theta_d, const double* p_d, double* acc) {
  /* Keeps the samples k = 0, every, ..., steps: xs (kept, nx, LANES), ys (kept, ny, LANES);
   * ref: nr x steps, shared by the lanes; p: np x LANES; scratch: (2 nx + ny) LANES numbers
   * (this state, the next and a kept sample's outputs to reduce), then room for [p; h].
   * With a spec and bounds
   * (else NULL), the kept samples are reduced instead (see reduce_sample): xs and ys are
   * not written, ys holds u as us, and acc (5 + n, LANES) the figures. */
  double *cur = scratch, *next = scratch + nx * LANES, *ybuf = scratch + 2 * nx * LANES, *tmp;
  double* ph = scratch + (2 * nx + ny) * LANES;
  const double* arg[4];
  double* res[2];
  long long k, i;
  for (i = 0; i < np * LANES; ++i) ph[i] = p[i];
  arg[0] = p;
  res[0] = ph + np * LANES;
  if (lane_prepare(arg, res)) return 3;
  for (i = 0; i < nx * LANES; ++i) cur[i] = x0[i];
  if (!spec)
    for (i = 0; i < nx * LANES; ++i) xs[i] = x0[i];
  for (k = 0; k < steps; ++k) {
    arg[0] = cur;
    arg[1] = times + k;
    arg[2] = ph;
    arg[3] = ref + k * nr;
    res[0] = next;
    /* No outputs where the sample is not kept: the step skips what only they need. */
    res[1] = k % every ? 0 : spec ? ybuf : ys + (k / every) * ny * LANES;
    if (lane_step(arg, res)) return 1;
    if (spec && k % every == 0) reduce_sample(spec, bounds, tol, theta_d, p_d, k / every, nx, cur, ybuf, acc, ys);
    if (!spec && (k + 1) % every == 0)
      for (i = 0; i < nx * LANES; ++i) xs[((k + 1) / every) * nx * LANES + i] = next[i];
    tmp = cur;
    cur = next;
    next = tmp;
  }
  arg[0] = times + steps;
  arg[1] = cur;
  arg[2] = ph;
  arg[3] = ref_end;
  res[0] = spec ? ybuf : ys + (steps / every) * ny * LANES;
  if (lane_final(arg, res)) return 2;
  if (spec) reduce_sample(spec, bounds, tol, theta_d, p_d, steps / every, nx, cur, ybuf, acc, ys);
  return 0;
}

/* Welch's sums of the kept controls' power per lane: us (kept, n, LANES) as lanes_loop keeps
 * them; window (segment) the periodic Hann window; segments of `segment` samples (a power of
 * two), half overlapping, each one's mean removed before the window (SciPy's welch). For
 * joint j of lane l, total[j * LANES + l] sums c_k |X_k|^2 over the one-sided bins k and
 * the segments (c_k = 1 at DC and Nyquist, 2 between), high the same from bin first_high on:
 * their ratio is the share of the power spectral density from that bin on (Welch's scalings
 * cancel in it). The FFT is radix 2, every butterfly over the lanes at once; re and im are
 * (segment, LANES) scratch. Returns 1 if segment is not a power of two >= 2. */
LANES_EXPORT int lanes_spectra(const double* us, long long kept, long long n, long long segment,
                               const double* window, long long first_high, double* high,
                               double* total, double* re, double* im, double* twiddle) {
  long long step = segment - segment / 2, count = (kept - segment / 2) / step, bits = 0;
  long long s, j, i, k, len, l;
  const double pi = 3.14159265358979323846;
  if (segment < 2 || (segment & (segment - 1))) return 1;
  while ((1LL << bits) < segment) ++bits;
  for (k = 0; k < segment / 2; ++k) { /* e^(-2 pi i k / segment) = cos - i sin */
    twiddle[2 * k] = cos(2 * pi * (double)k / (double)segment);
    twiddle[2 * k + 1] = sin(2 * pi * (double)k / (double)segment);
  }
  for (i = 0; i < n * LANES; ++i) high[i] = total[i] = 0;
  for (j = 0; j < n; ++j)
    for (s = 0; s < count; ++s) {
      double mean[LANES];
      for (l = 0; l < LANES; ++l) mean[l] = 0;
      for (i = 0; i < segment; ++i)
        for (l = 0; l < LANES; ++l) mean[l] += us[((s * step + i) * n + j) * LANES + l];
      for (l = 0; l < LANES; ++l) mean[l] /= (double)segment;
      for (i = 0; i < segment; ++i) { /* bit-reversed order, for the in-place passes */
        long long r = 0, v = i, b;
        for (b = 0; b < bits; ++b, v >>= 1) r = (r << 1) | (v & 1);
        for (l = 0; l < LANES; ++l) {
          re[r * LANES + l] = (us[((s * step + i) * n + j) * LANES + l] - mean[l]) * window[i];
          im[r * LANES + l] = 0;
        }
      }
      for (len = 2; len <= segment; len <<= 1) {
        long long half = len / 2, stride = segment / len;
        for (i = 0; i < segment; i += len)
          for (k = 0; k < half; ++k) {
            double wr = twiddle[2 * k * stride], wi = -twiddle[2 * k * stride + 1];
            double *ar = re + (i + k) * LANES, *ai = im + (i + k) * LANES;
            double *br = re + (i + k + half) * LANES, *bi = im + (i + k + half) * LANES;
            for (l = 0; l < LANES; ++l) {
              double tr = br[l] * wr - bi[l] * wi, ti = br[l] * wi + bi[l] * wr;
              br[l] = ar[l] - tr;
              bi[l] = ai[l] - ti;
              ar[l] += tr;
              ai[l] += ti;
            }
          }
      }
      for (k = 0; k <= segment / 2; ++k) {
        double c = (k == 0 || k == segment / 2) ? 1.0 : 2.0;
        for (l = 0; l < LANES; ++l) {
          double p = c * (re[k * LANES + l] * re[k * LANES + l] + im[k * LANES + l] * im[k * LANES + l]);
          total[j * LANES + l] += p;
          if (k >= first_high) high[j * LANES + l] += p;
        }
      }
    }
  return 0;
}
