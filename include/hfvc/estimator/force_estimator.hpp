// hfvc — estimator stage: the contact force from the residual, paper eq. (9).
//
//   F_hat = (J_c^T)^# r
//
// computed as the minimum-norm least-squares solution through a Householder QR of J_c^T
// (n x 3) and an SVD of its 3 x 3 triangular factor, so the error grows with cond(J_c), not
// with cond(J_c)^2 as with the normal equations. Directions of F_c in the null space of J_c^T
// (unobservable from the residual, e.g. contacts on links 1-2) are truncated: F_hat is then
// the observable part, and `rank` < 3 says so. The result is always finite.
#pragma once

#include "hfvc/common/params.hpp"

#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#include <Eigen/QR>

namespace hfvc {

struct ForceEstimatorParams {
  /// Singular values of J_c below rank_tolerance * sigma_max (or below min_singular_value)
  /// are treated as zero. Range (0, 1).
  double rank_tolerance = 1e-6;
  /// Absolute floor [m] for a singular value of J_c to count. Range [0, 1].
  double min_singular_value = 1e-9;

  template <class V>
  static void describe(V& v) {
    using P = ForceEstimatorParams;
    v(&P::rank_tolerance, {"rank_tolerance", "", between(0, 1), "singular values of J_c below this share of the largest are truncated"});
    v(&P::min_singular_value, {"min_singular_value", "m", within(0, 1), "absolute floor for a singular value of J_c to count"});
  }
  void validate() const { validateParams(*this, "estimator.", -1); }
};

/// Output of one estimate, also reported to the user.
struct ForceEstimate {
  Eigen::Vector3d F = Eigen::Vector3d::Zero();      ///< estimated contact force, world [N]
  Eigen::Vector3d sigma = Eigen::Vector3d::Zero();  ///< singular values of J_c, descending [m]
  int rank = 0;                                     ///< numerical rank of J_c (0..3)
  double sigma_min() const { return sigma[2]; }     ///< smallest singular value [m]
  double norm() const { return F.norm(); }          ///< |F_hat| [N]
};

class ForceEstimator {
 public:
  ForceEstimator(int n, ForceEstimatorParams params = {});  ///< validates; allocates workspace

  /// J_c: 3 x n contact Jacobian (world); r: n residual [N m]. Writes `out`. No allocation.
  /// A wrong size or a non-finite entry gives rank 0 and F = 0 (refused, nothing carried over).
  void estimate(const Eigen::Ref<const Eigen::Matrix<double, 3, Eigen::Dynamic>>& J_c,
                const Eigen::Ref<const Eigen::VectorXd>& r, ForceEstimate& out);

  const ForceEstimatorParams& params() const { return params_; }
  int n() const { return n_; }

 private:
  int n_;
  ForceEstimatorParams params_;
  Eigen::HouseholderQR<Eigen::Matrix<double, Eigen::Dynamic, 3>> qr_;
  Eigen::Matrix<double, Eigen::Dynamic, 3> Jt_;
  Eigen::VectorXd rhs_;
  Eigen::Matrix<double, 1, 1> work_;
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig_;  ///< closed-form 3 x 3 eigenvalues
};

}  // namespace hfvc
