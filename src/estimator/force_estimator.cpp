#include "hfvc/estimator/force_estimator.hpp"

#include "hfvc/common/validation.hpp"

#include <Eigen/SVD>

namespace hfvc {

ForceEstimator::ForceEstimator(int n, ForceEstimatorParams params)
    : n_(n), params_(params), qr_(n, 3), Jt_(n, 3), rhs_(n) {
  if (n < 3) throw ConfigError("estimator: needs n >= 3 joints (got " + std::to_string(n) + ")");
  params_.validate();
}

void ForceEstimator::estimate(const Eigen::Ref<const Eigen::Matrix<double, 3, Eigen::Dynamic>>& J_c,
                              const Eigen::Ref<const Eigen::VectorXd>& r, ForceEstimate& out) {
  if (J_c.cols() != n_ || r.size() != n_ || !J_c.allFinite() || !r.allFinite()) {
    out = ForceEstimate{};
    return;
  }
  // J_c^T = Q R (R upper triangular, 3 x 3). For r = J_c^T F: Q^T r = [R F; 0].
  Jt_ = J_c.transpose();
  qr_.compute(Jt_);
  rhs_ = r;
  const auto& h = qr_.matrixQR();
  if (!h.allFinite()) {  // finite but huge entries overflowed in the factorization
    out = ForceEstimate{};
    return;
  }
  const auto& hc = qr_.hCoeffs();
  for (Eigen::Index i = 0; i < 3; ++i) {  // rhs <- Q^T r, one reflector at a time
    auto tail = rhs_.tail(n_ - i);
    tail.applyHouseholderOnTheLeft(h.col(i).tail(n_ - i - 1), hc[i], work_.data());
  }
  const Eigen::Matrix3d R = h.topRows<3>().triangularView<Eigen::Upper>();
  // Singular values of J_c = those of R: square roots of the eigenvalues of R^T R (closed
  // form). Their absolute error is ~eps sigma_max^2 / sigma_min, so they decide the rank only
  // when sigma_min is well above the tolerance; near it, the SVD of R decides (exact).
  eig_.computeDirect(R.transpose() * R, Eigen::EigenvaluesOnly);
  const Eigen::Vector3d lam = eig_.eigenvalues().cwiseMax(0.0);  // ascending
  out.sigma << std::sqrt(lam[2]), std::sqrt(lam[1]), std::sqrt(lam[0]);
  const double tol_direct = std::max(params_.rank_tolerance * out.sigma[0], params_.min_singular_value);
  if (out.sigma[2] > 10.0 * tol_direct && std::isfinite(out.sigma[0])) {
    // Full rank, well conditioned: R F = (Q^T r)_head by back substitution.
    out.rank = 3;
    out.F = R.triangularView<Eigen::Upper>().solve(rhs_.head<3>());
  } else {
    // Rank-deficient or near the tolerance: minimum-norm solution through the SVD of R.
    const Eigen::JacobiSVD<Eigen::Matrix3d> svd(R, Eigen::ComputeFullU | Eigen::ComputeFullV);
    out.sigma = svd.singularValues();
    const double smax = out.sigma[0];
    const double tol = std::max(params_.rank_tolerance * smax, params_.min_singular_value);
    const Eigen::Vector3d b = svd.matrixU().transpose() * rhs_.head<3>();
    Eigen::Vector3d y = Eigen::Vector3d::Zero();
    out.rank = 0;
    for (int i = 0; i < 3; ++i) {
      if (out.sigma[i] > tol && std::isfinite(out.sigma[i])) {
        y[i] = b[i] / out.sigma[i];
        ++out.rank;
      }
    }
    out.F = svd.matrixV() * y;
  }
  if (!out.F.allFinite()) {  // only reachable with non-finite inputs; never return NaN
    out.F.setZero();
    out.rank = 0;
  }
}

}  // namespace hfvc
