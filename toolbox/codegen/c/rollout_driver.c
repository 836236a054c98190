/* Fixed-step rollout driver (hand-written; see toolbox/codegen/rollout.py).
 *
 * toolbox/codegen/rollout.py writes CasADi's generated C into "generated.c", which is
 * included here so that everything ends up in one translation unit:
 *   - `prepare_parameters` p -> h: the step's values that depend on the parameters
 *     alone (toolbox/codegen/hoisting.py), computed once per rollout instead of once per step;
 *   - a step (x, t, [p; h], r) -> (x_next, y) (`rk4_step` of the continuous loop,
 *     `sampled_step` of the sampled-data loop), with those values read from h;
 *   - `final_outputs` (t, x, p, r) -> y, which reads the p at the start of [p; h].
 * The step's name is in "loop_names.h" (LOOP_STEP, LOOP_STEP_WORK). This loop calls the
 * step once per step, reading the state from and writing the next state and the outputs
 * straight into the caller's arrays: the same operations, in the same order, on the same
 * numbers as CasADi's `mapaccum` of the unhoisted step, without its copies.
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

/* Scratch sizes the loop needs: the largest of the three generated functions' needs. */
ROLLOUT_EXPORT int rollout_loop_work(casadi_int* sz_arg, casadi_int* sz_res,
                                     casadi_int* sz_iw, casadi_int* sz_w) {
  casadi_int a[4], b[4], c[4];
  if (LOOP_STEP_WORK(a, a + 1, a + 2, a + 3)) return 1;
  if (final_outputs_work(b, b + 1, b + 2, b + 3)) return 1;
  if (prepare_parameters_work(c, c + 1, c + 2, c + 3)) return 1;
  *sz_arg = ROLLOUT_MAX(ROLLOUT_MAX(a[0], b[0]), c[0]);
  *sz_res = ROLLOUT_MAX(ROLLOUT_MAX(a[1], b[1]), c[1]);
  *sz_iw = ROLLOUT_MAX(ROLLOUT_MAX(a[2], b[2]), c[2]);
  *sz_w = ROLLOUT_MAX(ROLLOUT_MAX(a[3], b[3]), c[3]);
  return 0;
}

/* Whether a sample is valid: every state and the output rows `rows` finite, and the
 * output `margin_row` (if >= 0) at or above `tolerance` (a NaN margin is not). The
 * same rule as first_invalid_sample in toolbox/codegen/rollout.py. */
static int sample_valid(const casadi_real* x, casadi_int nx, const casadi_real* y,
                        const casadi_int* rows, casadi_int n_rows, casadi_int margin_row,
                        casadi_real tolerance) {
  casadi_int i;
  casadi_real sum = 0;
  /* A sum is finite only if every term is (a NaN or an infinity carries through); terms
   * whose sum overflows go on to the exact test. An addition a value, not a test and a
   * branch: 237 instructions a step became 152 (callgrind). */
  for (i = 0; i < nx; ++i) sum += x[i];
  for (i = 0; i < n_rows; ++i) sum += y[rows[i]];
  if (!isfinite(sum)) {
    for (i = 0; i < nx; ++i)
      if (!isfinite(x[i])) return 0;
    for (i = 0; i < n_rows; ++i)
      if (!isfinite(y[rows[i]])) return 0;
  }
  return margin_row < 0 || y[margin_row] >= tolerance;
}

ROLLOUT_EXPORT int rollout_loop(
    const casadi_real* x0, const casadi_real* p, const casadi_real* times,
    const casadi_real* ref, const casadi_real* ref_end, casadi_int steps, casadi_int nx,
    casadi_int ny, casadi_int nr, casadi_int np, casadi_int every, casadi_int nx_kept,
    casadi_real* xs, casadi_real* ys, casadi_real* scratch, const casadi_real** arg,
    casadi_real** res, casadi_int* iw, casadi_real* w, const casadi_int* rows,
    casadi_int n_rows, casadi_int margin_row, casadi_real tolerance,
    casadi_int* first_invalid) {
  /* Keeps the samples k = 0, every, 2 every, ..., steps (steps a multiple of every):
   * xs: nx_kept x (steps / every + 1), the first nx_kept states, and ys: ny x (steps /
   * every + 1), column-major;
   * ref: nr x steps (the step's last input); ref_end: what final_outputs takes last;
   * p: the np parameters; scratch: 2 nx numbers (this state and the next), then room
   * for [p; h]. Where a sample is not kept the step is given no outputs (a null pointer)
   * and skips the values only they need (toolbox/codegen/guards.py); it computes the
   * state from the same numbers whatever every is, so kept samples are the bits of every = 1.
   * With n_rows >= 0, *first_invalid is the first kept sample that is not valid
   * (sample_valid), or -1; with n_rows < 0 nothing is checked. */
  casadi_int k, i, phase = 0, kept = 0;
  casadi_real *cur = scratch, *next = scratch + nx, *tmp;
  casadi_real *ph = scratch + 2 * nx, *yk = ys, *xk = xs + nx_kept;
  if (n_rows >= 0) *first_invalid = -1;
  for (i = 0; i < np; ++i) ph[i] = p[i];
  arg[0] = p;
  res[0] = ph + np;
  if (prepare_parameters(arg, res, iw, w, 0)) return 3;
  for (i = 0; i < nx; ++i) cur[i] = x0[i];
  for (i = 0; i < nx_kept; ++i) xs[i] = x0[i];
  for (k = 0; k < steps; ++k) {
    arg[0] = cur;
    arg[1] = times + k;
    arg[2] = ph;
    arg[3] = ref + k * nr;
    res[0] = next;
    res[1] = phase == 0 ? yk : 0; /* no outputs where the sample is not kept */
    if (LOOP_STEP(arg, res, iw, w, 0)) return 1;
    if (phase == 0) {
      if (n_rows >= 0 && *first_invalid < 0 &&
          !sample_valid(cur, nx, yk, rows, n_rows, margin_row, tolerance))
        *first_invalid = kept;
      yk += ny;
      ++kept;
    }
    if (++phase == every) { /* counters, not k % every: a division costs 20-90 cycles */
      phase = 0;
      for (i = 0; i < nx_kept; ++i) xk[i] = next[i];
      xk += nx_kept;
    }
    tmp = cur;
    cur = next;
    next = tmp;
  }
  arg[0] = times + steps; /* final_outputs takes (t, x, p, r) */
  arg[1] = cur;
  arg[2] = ph;
  arg[3] = ref_end;
  res[0] = yk;
  if (final_outputs(arg, res, iw, w, 0)) return 2;
  if (n_rows >= 0 && *first_invalid < 0 &&
      !sample_valid(cur, nx, yk, rows, n_rows, margin_row, tolerance))
    *first_invalid = kept;
  return 0;
}
