/* Fixed-step rollout driver (hand-written; see toolbox/sim/rollout.py).
 *
 * toolbox/sim/rollout.py writes CasADi's generated C for a step (x, t, p, r) ->
 * (x_next, y) (`rk4_step` of the continuous loop, `sampled_step` of the sampled-data
 * loop) and `final_outputs` (t, x, p, r) -> y into "generated.c", which is included
 * here so that both end up in one translation unit, and the step's name into
 * "loop_names.h" (LOOP_STEP, LOOP_STEP_WORK). This loop calls the step once per
 * step, reading the state from and writing the next state and the outputs straight
 * into the caller's arrays: the same calls, in the same order, on the same numbers as
 * CasADi's `mapaccum` of the step, without its copies.
 */
#include "generated.c"
#include "loop_names.h"

/* Built with -fvisibility=hidden: only these two are exported. */
#if defined(__GNUC__)
#define ROLLOUT_EXPORT __attribute__((visibility("default")))
#else
#define ROLLOUT_EXPORT
#endif

#define ROLLOUT_MAX(a, b) ((a) > (b) ? (a) : (b))

/* Scratch sizes the loop needs: the larger of the two generated functions' needs. */
ROLLOUT_EXPORT int rollout_loop_work(casadi_int* sz_arg, casadi_int* sz_res,
                                     casadi_int* sz_iw, casadi_int* sz_w) {
  casadi_int a[4], b[4];
  if (LOOP_STEP_WORK(a, a + 1, a + 2, a + 3)) return 1;
  if (final_outputs_work(b, b + 1, b + 2, b + 3)) return 1;
  *sz_arg = ROLLOUT_MAX(a[0], b[0]);
  *sz_res = ROLLOUT_MAX(a[1], b[1]);
  *sz_iw = ROLLOUT_MAX(a[2], b[2]);
  *sz_w = ROLLOUT_MAX(a[3], b[3]);
  return 0;
}

ROLLOUT_EXPORT int rollout_loop(
    const casadi_real* x0, const casadi_real* p, const casadi_real* times,
    const casadi_real* ref, const casadi_real* ref_end, casadi_int steps, casadi_int nx,
    casadi_int ny, casadi_int nr, casadi_int every, casadi_real* xs, casadi_real* ys,
    casadi_real* scratch, const casadi_real** arg, casadi_real** res, casadi_int* iw,
    casadi_real* w) {
  /* Keeps the samples k = 0, every, 2 every, ..., steps (steps a multiple of every):
   * xs: nx x (steps / every + 1) and ys: ny x (steps / every + 1), column-major;
   * ref: nr x steps (the step's last input); ref_end: what final_outputs takes last;
   * scratch: 2 nx + ny numbers for the samples not kept. The step
   * reads and writes the same numbers whatever every is, so kept samples are the bits
   * of every = 1. */
  casadi_int k, i;
  casadi_real *cur = scratch, *next = scratch + nx, *ybuf = scratch + 2 * nx, *tmp;
  for (i = 0; i < nx; ++i) cur[i] = xs[i] = x0[i];
  for (k = 0; k < steps; ++k) {
    arg[0] = cur;
    arg[1] = times + k;
    arg[2] = p;
    arg[3] = ref + k * nr;
    res[0] = next;
    res[1] = (k % every == 0) ? ys + (k / every) * ny : ybuf;
    if (LOOP_STEP(arg, res, iw, w, 0)) return 1;
    if ((k + 1) % every == 0)
      for (i = 0; i < nx; ++i) xs[((k + 1) / every) * nx + i] = next[i];
    tmp = cur;
    cur = next;
    next = tmp;
  }
  arg[0] = times + steps; /* final_outputs takes (t, x, p, r) */
  arg[1] = cur;
  arg[2] = p;
  arg[3] = ref_end;
  res[0] = ys + (steps / every) * ny;
  return final_outputs(arg, res, iw, w, 0) ? 2 : 0;
}
