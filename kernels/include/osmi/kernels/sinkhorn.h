// Vectorised log-domain Sinkhorn (spec §11): the exact schedule of sinkhorn_log_ref (POT 0.8
// sinkhorn_log: column update, row update, marginal check on every 10th iteration from it = 0,
// result <C, P~> without the entropy term), with SIMD log-sum-exp along rows and columns on the
// active ISA (dispatch.h) and vmath's exp/log (<= 1.5 / 2.5 ulp).
//
// Differences from the reference are rounding only: M~ = -C/reg is formed once with the same
// double division; exp/log are vmath's instead of libm's; in float64, when min M~ >= -600 (the
// PML case: C <= sqrt(2), reg 0.01 gives -141), each log-sum-exp is evaluated in the factorised
// form s + log(sum_i exp(M~_ij) exp(f_i - s)) with s = max f and exp(M~) precomputed, which needs
// n instead of n1 x n2 exps per update and underflows nothing (sinkhorn_impl.h). Measured
// against sinkhorn_log_ref on random 10x10 point sets at reg = 0.01 (sinkhorn_simd_test):
// |dL| / L <= 1e-12 and the same iteration count. No allocation; scratch from the caller.
#pragma once
#include <cstddef>

#include "osmi/kernels/reference.h"

namespace osmi::kernels {

// float64, one problem. a [n1], b [n2], cost [n1][n2] row-major.
size_t sinkhorn_log_scratch_doubles(int n1, int n2);
SinkhornResult sinkhorn_log(int n1, int n2, const double* a, const double* b, const double* cost,
                            double reg, int max_iter, double tol, double* scratch);

// float32 variant of the same algorithm (all arithmetic in float). Against the float64
// reference: |dL| <= 1e-4 (spec §11's float32 tolerance; measured far below). A float32
// marginal error cannot fall much below 1e-7, so with tol = 1e-9 it runs max_iter iterations.
size_t sinkhorn_log_f32_scratch_floats(int n1, int n2);
SinkhornResult sinkhorn_log_f32(int n1, int n2, const float* a, const float* b, const float* cost,
                                float reg, int max_iter, float tol, float* scratch);

// Many problems of one size at once (e.g. the eval loop's 10x10 problems), float64, SIMD across
// problems: lane p of a vector is problem p of a group of 8 (AVX-512), 4 (AVX2), 2 (NEON), so
// every lane runs exactly the single-problem schedule; each problem stops at its own check (its
// iterate is frozen there) and the group ends when all have stopped. a [count][n1],
// b [count][n2], cost [count][n1][n2]; results [count].
size_t sinkhorn_log_batch_scratch_doubles(int n1, int n2);
void sinkhorn_log_batch(int count, int n1, int n2, const double* a, const double* b,
                        const double* cost, double reg, int max_iter, double tol,
                        SinkhornResult* results, double* scratch);

// Point-set form of sinkhorn_log (uniform weights, Euclidean cost), as sinkhorn_points_ref.
size_t sinkhorn_points_scratch_doubles_simd(int n1, int n2);
SinkhornResult sinkhorn_points(int n1, const double* src, int n2, const double* dst, double reg,
                               int max_iter, double tol, double* scratch);

// PML's ground-truth vertices (spec §11: "if a GT has only n < 10 valid vertices (SeqTR pads
// with -1), use the n valid ones"). A vertex with a negative coordinate is padding: valid ones
// are normalised (u, v) in [0, 1], SeqTR's padding is (-1, -1), and models/sinkhorn.py pml_loss
// drops rows by the same rule (y >= 0 in both coordinates). Moves the valid vertices of xy [n][2]
// to its front, in their order, and returns how many there are (0: none is valid).
int compact_valid_gt_vertices(int n, double* xy);

}  // namespace osmi::kernels
