// hfvc — the proprioceptive localizer's grid kernel (grid_kernel.hpp).
//
// Compiled with -fno-trapping-math (CMakeLists.txt): without it GCC keeps the kernel's selects as
// branches, which cannot be vectorized. It changes no value (IEEE arithmetic rounds the same);
// only floating-point exception flags may differ, which nothing reads.
#include "grid_kernel.hpp"

#include <algorithm>
#include <limits>

// The kernel is used where it is known to give score()'s bits: x86-64 with GCC or Clang and no
// fused multiply-add in the build (which the compiler could apply differently to the two paths;
// Eigen's packets use it on AArch64). Elsewhere the localizer scores its grid point by point.
#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__)) && !defined(__FMA__)
#define HFVC_GRID_KERNEL_EXACT 1
#else
#define HFVC_GRID_KERNEL_EXACT 0
#endif

namespace hfvc::grid_kernel {

namespace {

// score() for `count` grid points of one link, written as plain arithmetic so that the compiler
// vectorizes it across points; compiled twice (below), for the x86-64 baseline and for AVX2. It does
// score()'s operations in score()'s order, the order in which Eigen evaluates them there (R p:
// rows 0 and 1 from the left, row 2 paired from the right), so the results are score()'s to the
// bit: LocalizeGrid.TheGridKernelScoresAsTheRefinementDoes checks it for each instruction set.
// Neither x86-64 target enables fused multiply-add, which would round differently. (The arrays are
// restrict parameters: GCC does not take restrict from pointers copied out of a struct, and
// would need more run-time alias checks than it allows for 16 arrays.)
[[gnu::always_inline]] inline void scoreBody(const GridLink& L, const double* __restrict px, const double* __restrict py,
                                             const double* __restrict pz, const double* __restrict nx,
                                             const double* __restrict ny, const double* __restrict nz,
                                             double* __restrict ox0, double* __restrict ox1, double* __restrict ox2,
                                             double* __restrict on0, double* __restrict on1, double* __restrict on2,
                                             double* __restrict oF0, double* __restrict oF1, double* __restrict oF2,
                                             double* __restrict ofit2, int count) noexcept {
  const auto& R = L.R;
  const auto& A = L.A;
  const auto& B = L.B;
  const auto& C = L.C;
  for (int i = 0; i < count; ++i) {
    const double p0 = px[i], p1 = py[i], p2 = pz[i], m0 = nx[i], m1 = ny[i], m2 = nz[i];
    const double x0 = ((R[0][0] * p0 + R[0][1] * p1) + R[0][2] * p2) + L.t[0];
    const double x1 = ((R[1][0] * p0 + R[1][1] * p1) + R[1][2] * p2) + L.t[1];
    const double x2 = (R[2][0] * p0 + (R[2][1] * p1 + R[2][2] * p2)) + L.t[2];
    const double n0 = (R[0][0] * m0 + R[0][1] * m1) + R[0][2] * m2;
    const double n1 = (R[1][0] * m0 + R[1][1] * m1) + R[1][2] * m2;
    const double n2 = R[2][0] * m0 + (R[2][1] * m1 + R[2][2] * m2);
    // normalEquations(): BP.row(r) = -x x B.row(r); PC.col(c) = x x C.col(c)
    const double BP00 = -(x1 * B[0][2] - x2 * B[0][1]), BP01 = -(x2 * B[0][0] - x0 * B[0][2]), BP02 = -(x0 * B[0][1] - x1 * B[0][0]);
    const double BP10 = -(x1 * B[1][2] - x2 * B[1][1]), BP11 = -(x2 * B[1][0] - x0 * B[1][2]), BP12 = -(x0 * B[1][1] - x1 * B[1][0]);
    const double BP20 = -(x1 * B[2][2] - x2 * B[2][1]), BP21 = -(x2 * B[2][0] - x0 * B[2][2]), BP22 = -(x0 * B[2][1] - x1 * B[2][0]);
    const double PC00 = x1 * C[2][0] - x2 * C[1][0], PC10 = x2 * C[0][0] - x0 * C[2][0], PC20 = x0 * C[1][0] - x1 * C[0][0];
    const double PC01 = x1 * C[2][1] - x2 * C[1][1], PC11 = x2 * C[0][1] - x0 * C[2][1], PC21 = x0 * C[1][1] - x1 * C[0][1];
    const double PC02 = x1 * C[2][2] - x2 * C[1][2], PC12 = x2 * C[0][2] - x0 * C[2][2];  // (PC22: not read)
    // Q = A + BP + BP^T, then Q.row(r) += x x PC.row(r) (the entries the adjugate reads)
    const double Q00 = ((A[0][0] + BP00) + BP00) + (x1 * PC02 - x2 * PC01);
    const double Q01 = ((A[0][1] + BP01) + BP10) + (x2 * PC00 - x0 * PC02);
    const double Q02 = ((A[0][2] + BP02) + BP20) + (x0 * PC01 - x1 * PC00);
    const double Q11 = ((A[1][1] + BP11) + BP11) + (x2 * PC10 - x0 * PC12);
    const double Q12 = ((A[1][2] + BP12) + BP21) + (x0 * PC11 - x1 * PC10);
    const double Q22 = ((A[2][2] + BP22) + BP22) + (x0 * PC21 - x1 * PC20);
    const double b0 = L.h1[0] - (x1 * L.h2[2] - x2 * L.h2[1]);
    const double b1 = L.h1[1] - (x2 * L.h2[0] - x0 * L.h2[2]);
    const double b2 = L.h1[2] - (x0 * L.h2[1] - x1 * L.h2[0]);
    // Adjugate
    const double eps = 1e-12 * ((Q00 + (Q11 + Q22)) + 1.0);  // (Q.trace(): Eigen pairs a diagonal from the right)
    const double q00 = Q00 + eps, q11 = Q11 + eps, q22 = Q22 + eps;
    const double a00 = q11 * q22 - Q12 * Q12, a01 = Q02 * Q12 - Q01 * q22, a02 = Q01 * Q12 - Q02 * q11;
    const double a11 = q00 * q22 - Q02 * Q02, a12 = Q01 * Q02 - q00 * Q12, a22 = q00 * q11 - Q01 * Q01;
    const double det = q00 * a00 + Q01 * a01 + Q02 * a02;
    // (every lane divides; the unsolvable ones then take score()'s F = 0)
    const double G0 = (a00 * b0 + a01 * b1 + a02 * b2) / det, G1 = (a01 * b0 + a11 * b1 + a12 * b2) / det,
                 G2 = (a02 * b0 + a12 * b1 + a22 * b2) / det;
    const double F0 = det > 0.0 ? G0 : 0.0, F1 = det > 0.0 ? G1 : 0.0, F2 = det > 0.0 ? G2 : 0.0;
    const double fit2 = std::max(L.rr - ((F0 * b0 + F1 * b1) + F2 * b2) + L.rest, 0.0);
    const double f2 = (F0 * F0 + F1 * F1) + F2 * F2, push = -((F0 * n0 + F1 * n1) + F2 * n2);
    // a push (score()'s tests): solvable, F within the cone of the inward normal, a finite fit
    // (as selects of doubles, which vectorize; a chain of && does not)
    constexpr double inf = std::numeric_limits<double>::infinity();
    double pushed = fit2 <= std::numeric_limits<double>::max() ? fit2 : inf;
    pushed = push * push < f2 * L.cos_cone * L.cos_cone ? inf : pushed;
    pushed = push >= 0.0 ? pushed : inf;
    pushed = f2 > 0.0 ? pushed : inf;
    pushed = det > 0.0 ? pushed : inf;
    ox0[i] = x0, ox1[i] = x1, ox2[i] = x2, on0[i] = n0, on1[i] = n1, on2[i] = n2;
    oF0[i] = F0, oF1[i] = F1, oF2[i] = F2;
    ofit2[i] = pushed;
  }
}

#define HFVC_GRID_KERNEL_ARGS                                                                                     \
  L, in.px, in.py, in.pz, in.nx, in.ny, in.nz, out.x0, out.x1, out.x2, out.n0, out.n1, out.n2, out.F0, out.F1, out.F2, \
      out.fit2, count
[[maybe_unused]] void scoreBaseline(const GridLink& L, GridIn in, GridOut out, int count) noexcept {
  scoreBody(HFVC_GRID_KERNEL_ARGS);
}
#if HFVC_GRID_KERNEL_EXACT
__attribute__((target("avx2"))) void scoreAvx2(const GridLink& L, GridIn in, GridOut out, int count) noexcept {
  scoreBody(HFVC_GRID_KERNEL_ARGS);
}
#endif

}  // namespace

bool available(Isa isa) noexcept {
#if HFVC_GRID_KERNEL_EXACT
  if (isa == Isa::kBaseline) return true;
  __builtin_cpu_init();
  return isa == Isa::kAvx2 && __builtin_cpu_supports("avx2");  // (the processor's, and the OS saves its registers)
#else
  (void)isa;
  return false;
#endif
}

Isa best() noexcept {
  return available(Isa::kAvx2) ? Isa::kAvx2 : available(Isa::kBaseline) ? Isa::kBaseline : Isa::kNone;
}

void scoreGridPoints(const GridLink& L, GridIn in, GridOut out, int count, Isa isa) noexcept {
#if HFVC_GRID_KERNEL_EXACT
  if (isa == Isa::kAvx2) return scoreAvx2(L, in, out, count);
  scoreBaseline(L, in, out, count);
#else
  (void)L, (void)in, (void)out, (void)count, (void)isa;  // (never called: best() is kNone)
#endif
}

}  // namespace hfvc::grid_kernel
