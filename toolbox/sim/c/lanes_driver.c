/* Rollout driver for SIMD lanes (hand-written; see toolbox/sim/lanes.py).
 *
 * toolbox/sim/lanes.py writes "lanes.c": the step and the final outputs of a closed loop
 * as lane_step(arg, res, w) and lane_final(arg, res, w), every value LANES wide (one lane
 * per run), from CasADi's instruction list. This loop calls the step once per step for
 * LANES runs at once, like rollout_driver.c does for one. States and outputs are
 * lane-minor: nonzero i of lane l at [i * LANES + l].
 */
#include <immintrin.h>
#include <math.h>

#include "lanes_config.h" /* LANES, LANE_SZ_W, LANE_VECTOR and the instruction set */

/* glibc's vector math (libmvec): LANES doubles a call. */
#if defined(LANE_MVEC_AVX512)
#define MVEC(name) _ZGVeN8##name
#else
#define MVEC(name) _ZGVdN4##name
#endif
LANE_VECTOR MVEC(v_exp)(LANE_VECTOR);
LANE_VECTOR MVEC(v_sin)(LANE_VECTOR);
LANE_VECTOR MVEC(v_cos)(LANE_VECTOR);
LANE_VECTOR MVEC(v_tanh)(LANE_VECTOR);
LANE_VECTOR MVEC(v_log)(LANE_VECTOR);
LANE_VECTOR MVEC(vv_pow)(LANE_VECTOR, LANE_VECTOR);
LANE_VECTOR MVEC(vv_atan2)(LANE_VECTOR, LANE_VECTOR);

#include "lanes.c"

#if defined(__GNUC__)
#define LANES_EXPORT __attribute__((visibility("default")))
#else
#define LANES_EXPORT
#endif

LANES_EXPORT int lanes_loop(const double* x0, const double* p, const double* times,
                            const double* ref, const double* ref_end, long long steps,
                            long long nx, long long ny, long long nr, long long every,
                            double* xs, double* ys, double* scratch) {
  /* Keeps the samples k = 0, every, ..., steps: xs (kept, nx, LANES), ys (kept, ny, LANES);
   * ref: nr x steps, shared by the lanes; scratch: (2 nx + ny) LANES numbers. */
  static __thread double w[LANE_SZ_W][LANES] __attribute__((aligned(64)));
  double *cur = scratch, *next = scratch + nx * LANES, *ybuf = scratch + 2 * nx * LANES, *tmp;
  const double* arg[4];
  double* res[2];
  long long k, i;
  for (i = 0; i < nx * LANES; ++i) cur[i] = xs[i] = x0[i];
  for (k = 0; k < steps; ++k) {
    arg[0] = cur;
    arg[1] = times + k;
    arg[2] = p;
    arg[3] = ref + k * nr;
    res[0] = next;
    res[1] = (k % every == 0) ? ys + (k / every) * ny * LANES : ybuf;
    if (lane_step(arg, res, w)) return 1;
    if ((k + 1) % every == 0)
      for (i = 0; i < nx * LANES; ++i) xs[((k + 1) / every) * nx * LANES + i] = next[i];
    tmp = cur;
    cur = next;
    next = tmp;
  }
  arg[0] = times + steps;
  arg[1] = cur;
  arg[2] = p;
  arg[3] = ref_end;
  res[0] = ys + (steps / every) * ny * LANES;
  return lane_final(arg, res, w) ? 2 : 0;
}
