#include "hfvc/observer/gravity_fit.hpp"

#include "hfvc/common/validation.hpp"

#include <Eigen/Eigenvalues>
#include <Eigen/LU>

#include <cmath>
#include <string>

namespace hfvc {

GravityFit::GravityFit(int n, GravityFitParams params) : n_(n), params_(params) {
  if (n < 1) throw ConfigError("observer.gravity_fit: n must be >= 1 (got " + std::to_string(n) + ")");
  validateParams(params_, "observer.gravity_fit.", n);
}

GravityFitState GravityFit::makeState() const {
  GravityFitState s;
  s.dg = s.dg0 = Eigen::VectorXd::Zero(n_);
  return s;
}

void GravityFit::clear(GravityFitState& s) const {
  s.fitted = s.rejected = false;
  s.scale = s.mass = 0.0;
  s.moment.setZero();
  s.dg.setZero();
  s.dg0.setZero();
}

namespace {
using Vec5 = Eigen::Matrix<double, 5, 1>;
using Mat5 = Eigen::Matrix<double, 5, 5>;
}  // namespace

void GravityFit::fit(GravityFitState& s, const Eigen::Ref<const Eigen::VectorXd>& bias,
                     const Eigen::Ref<const Eigen::VectorXd>& g0, const Eigen::Matrix<double, Eigen::Dynamic, 4>& Y0) const {
  clear(s);
  if (!enabled()) return;
  // Columns: 0 = g_used (scale), 1..4 = Y_load (m, m c). The normal equations of the columns in
  // use, each normalized to unit length, with a ridge; a column not in use stays 0 (identity row).
  Mat5 N = Mat5::Zero();
  Vec5 b = Vec5::Zero(), unit = Vec5::Zero();
  auto column = [&](int j) -> double {  // |a_j|, or 0 if the column is not used
    if (j == 0) return params_.scale ? g0.norm() : 0.0;
    return params_.load ? Y0.col(j - 1).norm() : 0.0;
  };
  auto a = [&](int j, int i) { return j == 0 ? g0[i] : Y0(i, j - 1); };
  for (int j = 0; j < 5; ++j) {
    const double len = column(j);
    unit[j] = len > 1e-12 && std::isfinite(len) ? 1.0 / len : 0.0;
  }
  for (int j = 0; j < 5; ++j) {
    if (unit[j] == 0.0) continue;
    for (int i = 0; i < n_; ++i) b[j] -= a(j, i) * unit[j] * bias[i];  // fits dg(q0) = -b0
    for (int k = 0; k < 5; ++k) {
      if (unit[k] == 0.0) continue;
      double sum = 0.0;
      for (int i = 0; i < n_; ++i) sum += a(j, i) * a(k, i);
      N(j, k) = sum * unit[j] * unit[k];
    }
  }
  const double largest = Eigen::SelfAdjointEigenSolver<Mat5>(N, Eigen::EigenvaluesOnly).eigenvalues().maxCoeff();
  if (!(largest > 0.0) || !std::isfinite(largest)) return;
  for (int j = 0; j < 5; ++j) N(j, j) += unit[j] == 0.0 ? 1.0 : params_.ridge * largest;
  const Vec5 theta = unit.cwiseProduct(N.partialPivLu().solve(b));
  if (!theta.allFinite()) return;

  const double mass = theta[1];
  const Eigen::Vector3d moment = theta.tail<3>();
  if (std::abs(theta[0]) > params_.max_scale || std::abs(mass) > params_.max_mass ||
      moment.norm() > params_.max_mass * params_.max_com) {
    s.rejected = true;
    return;
  }
  s.fitted = true;
  s.scale = theta[0];
  s.mass = mass;
  s.moment = moment;
  evaluate(s, g0, Y0);
  s.dg0 = s.dg;
}

void GravityFit::evaluate(GravityFitState& s, const Eigen::Ref<const Eigen::VectorXd>& g,
                          const Eigen::Matrix<double, Eigen::Dynamic, 4>& Y) const {
  if (!s.fitted) {
    s.dg.setZero();
    return;
  }
  s.dg = s.scale * g;
  s.dg.noalias() += Y.col(0) * s.mass;
  s.dg.noalias() += Y.rightCols<3>() * s.moment;
}

}  // namespace hfvc
