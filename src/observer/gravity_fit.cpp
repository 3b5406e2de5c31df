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
  auto a = [&](int j, int i) { return j == 0 ? g0[i] : Y0(i, j - 1); };
  auto solve = [&](bool scale, bool load, Vec5& theta) {
    Mat5 N = Mat5::Zero();
    Vec5 b = Vec5::Zero(), unit = Vec5::Zero();
    for (int j = 0; j < 5; ++j) {
      const double len = (j == 0 ? scale : load) ? (j == 0 ? g0.norm() : Y0.col(j - 1).norm()) : 0.0;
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
    if (!(largest > 0.0) || !std::isfinite(largest)) return false;
    for (int j = 0; j < 5; ++j) N(j, j) += unit[j] == 0.0 ? 1.0 : params_.ridge * largest;
    theta = unit.cwiseProduct(N.partialPivLu().solve(b));
    return theta.allFinite();
  };
  auto centre_ok = [&](const Vec5& t) { return t.tail<3>().norm() <= params_.max_com * std::abs(t[1]); };
  Vec5 theta = Vec5::Zero();
  bool ok = solve(params_.scale, params_.load, theta);
  // a load whose centre is out of reach (an offset, or no load at all): the scale alone, if fitted
  if (ok && params_.load && params_.scale && !centre_ok(theta)) ok = solve(true, false, theta);
  if (!ok || std::abs(theta[0]) > params_.max_scale || std::abs(theta[1]) > params_.max_mass || !centre_ok(theta)) {
    s.rejected = true;
    return;
  }
  s.fitted = true;
  s.scale = theta[0];
  s.mass = theta[1];
  s.moment = theta.tail<3>();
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
  if (!params_.load) return;  // (Y is then not needed, and the Pipeline does not compute it)
  s.dg.noalias() += Y.col(0) * s.mass;
  s.dg.noalias() += Y.rightCols<3>() * s.moment;
}

}  // namespace hfvc
