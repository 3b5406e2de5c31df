// hfvc — the proprioceptive localizer's grid kernel (internal): score() for many surface points of
// one link at once, as plain arithmetic on arrays that the compiler vectorizes across points.
// Not installed; used by proprioceptive_localizer.cpp only.
#pragma once

namespace hfvc::grid_kernel {

/// One link's constants for scoring its grid points: its placement (R, t), the blocks of its
/// normal equations H = [A B; B^T C], h = [h1; h2], |r_1..k|^2 (rr), |r_k+1..n|^2 (rest), and the
/// cone's half-angle cosine.
struct GridLink {
  double R[3][3], t[3], A[3][3], B[3][3], C[3][3], h1[3], h2[3], rr, rest, cos_cone;
};
/// The link's grid points, by coordinate: link-frame points p and outward normals n.
struct GridIn {
  const double *px, *py, *pz, *nx, *ny, *nz;
};
/// Per point: the world point x, the world normal n, the least-squares force F and the squared
/// fit (infinity: not a push), by coordinate.
struct GridOut {
  double *x0, *x1, *x2, *n0, *n1, *n2, *F0, *F1, *F2, *fit2;
};

/// The instruction sets the kernel is compiled for (x86-64 without fused multiply-add in the
/// build; elsewhere none: kNone, and the localizer scores its grid point by point).
enum class Isa { kNone = -1, kBaseline = 0, kAvx2 = 1 };
/// Whether the kernel is built for `isa` and this processor (and OS) runs it.
bool available(Isa isa) noexcept;
/// The fastest available one, or kNone (read once, at configuration).
Isa best() noexcept;

/// ProprioceptiveLocalizer::score() for `count` points: the same operations in the same order, so
/// the same bits with either instruction set (LocalizeGrid.TheGridKernelScoresAsTheRefinementDoes).
/// `isa` must be available (not kNone). No allocation.
void scoreGridPoints(const GridLink& L, GridIn in, GridOut out, int count, Isa isa) noexcept;

}  // namespace hfvc::grid_kernel
