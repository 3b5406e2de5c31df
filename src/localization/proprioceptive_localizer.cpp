#include "hfvc/localization/proprioceptive_localizer.hpp"

#include "hfvc/common/validation.hpp"
#include "grid_kernel.hpp"


#include <algorithm>
#include <cmath>
#include <limits>

namespace hfvc {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr int kMaxTries = 6;      ///< candidates tried (refined and checked) for the fix and for the alternative
constexpr int kMaxRefineIterations = 12;
constexpr int kMaxSeeds = 3;  ///< grid candidates refined as starting points
constexpr Eigen::Index kUnderdeterminedLinks = 3;  ///< links 1..3: at most 3 equations for a push's 5 unknowns

}  // namespace

const char* localizationStatusName(LocalizationStatus s) {
  switch (s) {
    case LocalizationStatus::kValid: return "valid";
    case LocalizationStatus::kNoForce: return "no_force";
    case LocalizationStatus::kUnexplained: return "unexplained";
    case LocalizationStatus::kAmbiguous: return "ambiguous";
    case LocalizationStatus::kConfirming: return "confirming";
    case LocalizationStatus::kInvalidInput: return "invalid_input";
    case LocalizationStatus::kUnlocalizable: return "unlocalizable";
  }
  return "?";
}

void ProprioceptiveLocalizerParams::validate(int n, const std::string& at) const {
  validateParams(*this, at, n);
  if (min_link > n)
    throw ConfigError(at + "min_link: must be in [1, " + std::to_string(n) + "] (got " + std::to_string(min_link) + ")");
}

ProprioceptiveLocalizer::ProprioceptiveLocalizer(const RobotModel& model, ProprioceptiveLocalizerParams params)
    : model_(model), params_(params) {
  params_.validate(model.n());
  cos_cone_ = std::cos(params_.cone_angle);
  const double h = params_.spacing;
  // links lower_link..min_link-1 (link 4 with the default min_link 5) are searched as
  // alternatives only: they cannot fix a point, but a push there can explain r as well as one
  // on the candidate links (docs/method.md#proprioceptive-limits)
  const int lower_link = params_.lower_alternatives ? std::min<int>(params_.min_link, static_cast<int>(kUnderdeterminedLinks) + 1)
                                           : params_.min_link;
  for (int k = lower_link; k <= model.n(); ++k) {
    const auto& cyls = model.linkGeometry(k);
    for (int ci = 0; ci < static_cast<int>(cyls.size()); ++ci) {
      const LinkCylinder& c = cyls[static_cast<size_t>(ci)];
      const double R = c.radius, L = c.length;
      auto add = [&](const SurfacePoint& s) {
        Eigen::Vector3d p, nrm;
        surface(s, p, nrm);
        // not inside (or in a crevice with) another cylinder of the same link
        for (int cj = 0; cj < static_cast<int>(cyls.size()); ++cj)
          if (cj != ci && cyls[static_cast<size_t>(cj)].signedDistance(p) < params_.clearance) return;
        grid_.push_back(s);
        for (int d = 0; d < 3; ++d) {
          grid_soa_[static_cast<size_t>(d)].push_back(p[d]);
          grid_soa_[static_cast<size_t>(3 + d)].push_back(nrm[d]);
        }
      };
      const int n_theta = std::max(8, static_cast<int>(std::ceil(2.0 * M_PI * R / h)));
      const int n_z = std::max(1, static_cast<int>(std::ceil(L / h)));
      for (int j = 0; j < n_z; ++j)
        for (int i = 0; i < n_theta; ++i)
          add({k, ci, 0, 2.0 * M_PI * (i + 0.5) / n_theta, -0.5 * L + L * (j + 0.5) / n_z});
      const int n_cap = static_cast<int>(std::floor(R / h));
      for (int patch : {1, -1})
        for (int a = -n_cap; a <= n_cap; ++a)
          for (int b = -n_cap; b <= n_cap; ++b)
            if (std::hypot(a * h, b * h) <= R - 0.25 * h) add({k, ci, patch, a * h, b * h});
    }
    if (k < params_.min_link) first_candidate_ = grid_.size();
  }
  if (grid_.size() == first_candidate_)
    throw ConfigError("localization.proprioceptive.min_link: links " + std::to_string(params_.min_link) + ".." +
                      std::to_string(model.n()) + " have no collision geometry to locate a contact on");
  // per link: the cylinders' inverse poses and a bounding sphere (link frame), for the
  // inside-the-robot tests
  inv_pose_.resize(static_cast<size_t>(model.n()) + 1);
  bound_c_.assign(static_cast<size_t>(model.n()) + 1, Eigen::Vector3d::Zero());
  bound_r_.assign(static_cast<size_t>(model.n()) + 1, -1.0);
  for (int k = 1; k <= model.n(); ++k) {
    const auto& cyls = model.linkGeometry(k);
    if (cyls.empty()) continue;
    Eigen::Vector3d c = Eigen::Vector3d::Zero();
    for (const LinkCylinder& cy : cyls) {
      inv_pose_[static_cast<size_t>(k)].push_back(cy.pose_in_link.inverse());
      c += cy.pose_in_link.translation();
    }
    c /= static_cast<double>(cyls.size());
    double rad = 0.0;
    for (const LinkCylinder& cy : cyls)
      rad = std::max(rad, (cy.pose_in_link.translation() - c).norm() + std::hypot(cy.radius, 0.5 * cy.length));
    bound_c_[static_cast<size_t>(k)] = c;
    bound_r_[static_cast<size_t>(k)] = rad;
  }
  rejected_.assign(grid_.size(), 0);
  isa_ = static_cast<int>(grid_kernel::best());
  for (auto& v : out_soa_) v.assign(grid_.size(), 0.0);
  H_.assign(static_cast<size_t>(model.n()), Eigen::Matrix<double, 6, 6>::Zero());
  h_.assign(static_cast<size_t>(model.n()), Eigen::Matrix<double, 6, 1>::Zero());
  rr_.assign(static_cast<size_t>(model.n()), 0.0);
  rest_.assign(static_cast<size_t>(model.n()), 0.0);
  r_ = e0_ = Eigen::VectorXd::Zero(model.n());
  Je_ = Eigen::MatrixXd::Zero(model.n(), 2);
  seeds_.resize(kMaxSeeds);
  seed_grid_.resize(kMaxSeeds);
}

void ProprioceptiveLocalizer::surface(const SurfacePoint& s, Eigen::Vector3d& p_link, Eigen::Vector3d& n_link) const {
  const LinkCylinder& c = model_.linkGeometry(s.link)[static_cast<size_t>(s.cylinder)];
  const double R = c.radius, half = 0.5 * c.length;
  Eigen::Vector3d p, nrm;
  if (s.patch == 0) {
    p << R * std::cos(s.u), R * std::sin(s.u), std::clamp(s.v, -half, half);
    nrm << std::cos(s.u), std::sin(s.u), 0.0;
  } else {
    double x = s.u, y = s.v;
    const double rho = std::hypot(x, y);
    if (rho > R) x *= R / rho, y *= R / rho;
    p << x, y, s.patch * half;
    nrm << 0.0, 0.0, static_cast<double>(s.patch);
  }
  p_link = c.pose_in_link * p;
  n_link = c.pose_in_link.linear() * nrm;
}

void ProprioceptiveLocalizer::surfaceTangents(const SurfacePoint& s, Eigen::Vector3d& du_link,
                                              Eigen::Vector3d& dv_link) const noexcept {
  // the derivatives of surface()'s point along the refinement's two coordinates, in metres (the
  // side's u as arc length R u). At a rim they are the patch's own: a step across it is wrapped
  // onto the neighbouring patch (wrap()), not clamped. Only a cap point outside its circle
  // (never left so by the refinement) has the clamped point's derivative; a side point beyond
  // the side's ends (|v| > half: never left so either, but fitResidual accepts one) keeps the
  // side's dv, although surface() clamps it.
  const LinkCylinder& c = model_.linkGeometry(s.link)[static_cast<size_t>(s.cylinder)];
  const double R = c.radius;
  Eigen::Vector3d du, dv;
  if (s.patch == 0) {
    du << -std::sin(s.u), std::cos(s.u), 0.0;
    dv << 0.0, 0.0, 1.0;
  } else {
    const double rho = std::hypot(s.u, s.v);
    if (rho > R) {  // outside the cap: surface() projects onto the circle, R/rho (I - e e^T)
      const double ex = s.u / rho, ey = s.v / rho, f = R / rho;
      du << f * (1.0 - ex * ex), -f * ex * ey, 0.0;
      dv << -f * ex * ey, f * (1.0 - ey * ey), 0.0;
    } else {
      du << 1.0, 0.0, 0.0;
      dv << 0.0, 1.0, 0.0;
    }
  }
  du_link = c.pose_in_link.linear() * du;
  dv_link = c.pose_in_link.linear() * dv;
}

double ProprioceptiveLocalizer::distanceToLink(const RobotData& data, int k, const Eigen::Vector3d& x) const {
  const Eigen::Vector3d p = data.pin.oMi[static_cast<size_t>(k)].actInv(x);
  double d = kInf;
  for (const LinkCylinder& c : model_.linkGeometry(k)) d = std::min(d, c.signedDistance(p));
  return d;
}

bool ProprioceptiveLocalizer::insideRobot(const RobotData& data, const Eigen::Vector3d& x, int except_link,
                                          int except_cylinder, double margin) const {
  for (int k = 1; k <= model_.n(); ++k) {
    const size_t K = static_cast<size_t>(k);
    if (bound_r_[K] < 0.0) continue;
    const Eigen::Vector3d p = data.pin.oMi[K].actInv(x);
    if ((p - bound_c_[K]).norm() > bound_r_[K] + margin) continue;
    const auto& cyls = model_.linkGeometry(k);
    for (int ci = 0; ci < static_cast<int>(cyls.size()); ++ci) {
      if (k == except_link && (except_cylinder < 0 || ci == except_cylinder)) continue;
      const Eigen::Vector3d pc = inv_pose_[K][static_cast<size_t>(ci)] * p;
      if (cyls[static_cast<size_t>(ci)].signedDistanceLocal(pc) < margin) return true;
    }
  }
  return false;
}

void ProprioceptiveLocalizer::prepareLinks(const RobotData& data, const Eigen::Ref<const Eigen::VectorXd>& r) noexcept {
  const int n = model_.n();
  Eigen::Matrix<double, 6, 6> H = Eigen::Matrix<double, 6, 6>::Zero();
  Eigen::Matrix<double, 6, 1> h = Eigen::Matrix<double, 6, 1>::Zero();
  double rr = 0.0;
  const double total = r.squaredNorm();
  for (int k = 1; k <= n; ++k) {
    // world joint Jacobian column of joint k (crba WORLD): [v at the world origin; omega]
    const Eigen::Matrix<double, 6, 1> S = data.pin.J.col(k - 1);
    H.noalias() += S * S.transpose();
    h += S * r[k - 1];
    rr += r[k - 1] * r[k - 1];
    H_[static_cast<size_t>(k - 1)] = H;
    h_[static_cast<size_t>(k - 1)] = h;
    rr_[static_cast<size_t>(k - 1)] = rr;
    rest_[static_cast<size_t>(k - 1)] = std::max(total - rr, 0.0);
  }
  r_norm_ = std::sqrt(total);
  r_ = r;
}

// F(p) = argmin |r - J_p^T F|^2 with J_p^T F = B [F; p x F] = B G F, G = [I; [p]x]:
//   (G^T H G) F = G^T h,  fit^2 = |r_1..k|^2 - 2 F.(G^T h) + F.(G^T H G) F + |r_k+1..n|^2.
void ProprioceptiveLocalizer::score(const RobotData& data, Candidate& c) noexcept {
  Eigen::Vector3d p_link, n_link;
  surface(c.s, p_link, n_link);
  score(data, c, p_link, n_link);
}

namespace {

// Q = G^T H G and b = G^T h at the world point x, G = [I; [x]x]:
// Q = A + Bm P - P Bm^T - P C P with P = [x]x (P^T = -P), by cross products; b = h1 - P h2
[[gnu::always_inline]] inline void normalEquations(const Eigen::Matrix<double, 6, 6>& H, const Eigen::Matrix<double, 6, 1>& h,
                            const Eigen::Vector3d& x, Eigen::Matrix3d& Q, Eigen::Vector3d& b) noexcept {
  Eigen::Matrix3d BP, PC;
  for (int i = 0; i < 3; ++i) {
    BP.row(i) = -x.cross(Eigen::Vector3d(H.block<1, 3>(i, 3).transpose())).transpose();  // Bm.row(i) P
    PC.col(i) = x.cross(Eigen::Vector3d(H.block<3, 1>(3, 3 + i)));                       // P C.col(i)
  }
  Q = H.topLeftCorner<3, 3>() + BP + BP.transpose();
  for (int i = 0; i < 3; ++i) Q.row(i) += x.cross(Eigen::Vector3d(PC.row(i).transpose())).transpose();  // - (P C) P
  b = h.head<3>() - x.cross(Eigen::Vector3d(h.tail<3>()));
}

// The adjugate of Q + eps I (Q symmetric positive semi-definite; a rank-deficient Q, a link with
// fewer than 3 joints before it, is regularized towards the minimum-norm force): its six
// distinct entries a00 a01 a02 a11 a12 a22, and det (<= 0 or not finite: no solution);
// (Q + eps I)^-1 = adj / det.
struct Adjugate {
  double a00, a01, a02, a11, a12, a22, det;
  [[gnu::always_inline]] explicit Adjugate(const Eigen::Matrix3d& Q) noexcept {
    const double eps = 1e-12 * (Q.trace() + 1.0);
    const double q00 = Q(0, 0) + eps, q11 = Q(1, 1) + eps, q22 = Q(2, 2) + eps, q01 = Q(0, 1), q02 = Q(0, 2), q12 = Q(1, 2);
    a00 = q11 * q22 - q12 * q12, a01 = q02 * q12 - q01 * q22, a02 = q01 * q12 - q02 * q11;
    a11 = q00 * q22 - q02 * q02, a12 = q01 * q02 - q00 * q12, a22 = q00 * q11 - q01 * q01;
    det = q00 * a00 + q01 * a01 + q02 * a02;
  }
  /// adj v (divide by det for (Q + eps I)^-1 v)
  Eigen::Vector3d times(const Eigen::Vector3d& v) const noexcept {
    return {a00 * v[0] + a01 * v[1] + a02 * v[2], a01 * v[0] + a11 * v[1] + a12 * v[2], a02 * v[0] + a12 * v[1] + a22 * v[2]};
  }
};

}  // namespace

void ProprioceptiveLocalizer::score(const RobotData& data, Candidate& c, const Eigen::Vector3d& p_link,
                                    const Eigen::Vector3d& n_link) noexcept {
  ++evaluated_;
  const pinocchio::SE3& T = data.pin.oMi[static_cast<size_t>(c.s.link)];
  c.x = T.act(p_link);
  c.n = T.rotation() * n_link;
  const size_t k = static_cast<size_t>(c.s.link - 1);
  Eigen::Matrix3d Q;
  Eigen::Vector3d b;
  normalEquations(H_[k], h_[k], c.x, Q, b);
  const Adjugate adj(Q);
  if (!(adj.det > 0.0)) {
    c.F.setZero();
    c.fit2 = kInf;
    return;
  }
  c.F = adj.times(b);
  c.F /= adj.det;
  // fit^2 = |r|^2 - 2 F.b + F.Q F = |r|^2 - F.b at the minimum
  c.fit2 = std::max(rr_[k] - c.F.dot(b) + rest_[k], 0.0);
  // a push: F within cone_angle (< pi/2) of the inward normal, -F.n >= |F| cos(cone_angle), squared
  const double f2 = c.F.squaredNorm(), in = -c.F.dot(c.n);
  if (!(f2 > 0.0) || !(in >= 0.0) || in * in < f2 * cos_cone_ * cos_cone_ || !std::isfinite(c.fit2)) c.fit2 = kInf;
}

// d e / d s for e(s) = r - J_p^T F(p), F(p) the least-squares force at the surface point p(s)
// (variable projection: F moves with p). With w = G F, G = [I; [x]x], Q F = b:
//   dF = Q^-1 (db - dQ F) = Q^-1 (dx x ((H w)_2 - h_2) - G^T H [0; dx x F]),
//   dw = [dF; dx x F + x x dF],  de_j = -S_j . dw  (joints j before the link; 0 after it).
void ProprioceptiveLocalizer::fitJacobian(const RobotData& data, const Candidate& c,
                                          Eigen::Ref<Eigen::MatrixXd> Je) const noexcept {
  Je.setZero();
  const size_t k = static_cast<size_t>(c.s.link - 1);
  const Eigen::Matrix<double, 6, 6>& H = H_[k];
  Eigen::Matrix3d Q;
  Eigen::Vector3d b;
  normalEquations(H, h_[k], c.x, Q, b);
  const Adjugate adj(Q);
  if (!(adj.det > 0.0) || !std::isfinite(adj.det)) return;
  const Eigen::Vector3d& x = c.x;
  const Eigen::Vector3d& F = c.F;
  Eigen::Matrix<double, 6, 1> w;
  w << F, x.cross(F);
  const Eigen::Matrix<double, 6, 1> Hw = H * w;
  const Eigen::Vector3d g2 = Hw.tail<3>() - h_[k].tail<3>();
  Eigen::Vector3d t_link[2];
  surfaceTangents(c.s, t_link[0], t_link[1]);
  const auto& R = data.pin.oMi[static_cast<size_t>(c.s.link)].rotation();
  for (int d = 0; d < 2; ++d) {
    const Eigen::Vector3d dx = R * t_link[d];
    const Eigen::Vector3d t = dx.cross(F);
    const Eigen::Matrix<double, 6, 1> u = H.rightCols<3>() * t;
    const Eigen::Vector3d rhs = dx.cross(g2) - (u.head<3>() - x.cross(Eigen::Vector3d(u.tail<3>())));
    const Eigen::Vector3d dF = adj.times(rhs) / adj.det;
    const Eigen::Vector3d dm = t + x.cross(dF);
    for (int j = 0; j < c.s.link; ++j) {
      const auto S = data.pin.J.col(j);
      Je(j, d) = -(S.head<3>().dot(dF) + S.tail<3>().dot(dm));
    }
  }
}

// Moves a surface point that left its patch onto the neighbouring one (side <-> cap), so that the
// refinement can cross the cylinder's rim.
void ProprioceptiveLocalizer::wrap(SurfacePoint& s) const noexcept {
  const LinkCylinder& c = model_.linkGeometry(s.link)[static_cast<size_t>(s.cylinder)];
  const double R = c.radius, half = 0.5 * c.length;
  if (s.patch == 0) {
    if (std::abs(s.v) > half) {
      const double over = std::min(std::abs(s.v) - half, R), rho = R - over;
      s.patch = s.v > 0 ? 1 : -1;
      const double a = s.u;
      s.u = rho * std::cos(a);
      s.v = rho * std::sin(a);
    }
  } else {
    const double rho = std::hypot(s.u, s.v);
    if (rho > R) {
      const double over = std::min(rho - R, half);
      const double a = std::atan2(s.v, s.u);
      s.v = s.patch * (half - over);
      s.u = a;
      s.patch = 0;
    }
  }
}

// Gauss-Newton / Levenberg-Marquardt on the fit's residual vector e(s) = r - J_p^T F(p) over the
// two surface coordinates (in metres: R angle and height on the side, x and y on a cap), with
// analytic derivatives (fitJacobian); F(p) is re-solved at each point (variable projection). A step
// that would take p farther than `reach` from where it started is refused, as a step that does
// not improve the fit is (docs/method.md#seed-reach).
void ProprioceptiveLocalizer::refine(const RobotData& data, Candidate& c, double reach) noexcept {
  auto scale = [&](const SurfacePoint& s) {
    return s.patch == 0 ? model_.linkGeometry(s.link)[static_cast<size_t>(s.cylinder)].radius : 1.0;
  };
  fitResidualOf(data, c, e0_);  // (c is scored: a grid point's copy, or the track)
  const Eigen::Vector3d x0 = c.x;
  double lambda = 1e-3;
  Candidate trial;
  for (int it = 0; it < kMaxRefineIterations; ++it) {
    if (!std::isfinite(c.fit2)) return;
    const double sc = scale(c.s);
    fitJacobian(data, c, Je_);
    const Eigen::Matrix2d A = Je_.transpose() * Je_;
    const Eigen::Vector2d g = Je_.transpose() * e0_;
    bool improved = false;
    for (int tries = 0; tries < 6 && !improved; ++tries) {
      Eigen::Matrix2d Al = A;
      Al.diagonal() *= 1.0 + lambda;
      Al.diagonal().array() += 1e-12;
      Eigen::Vector2d step = -Al.ldlt().solve(g);
      const double len = step.norm(), max_len = params_.spacing;
      if (len > max_len) step *= max_len / len;
      trial = c;
      trial.s.u += step[0] / sc;
      trial.s.v += step[1];
      wrap(trial.s);
      score(data, trial);
      if (trial.fit2 < c.fit2 && (trial.x - x0).norm() <= reach) {
        improved = true;
        const bool done = step.norm() < params_.refine_tolerance;
        c = trial;
        lambda = std::max(lambda * 0.3, 1e-7);
        if (done) return;
        fitResidualOf(data, c, e0_);  // (only at a step taken, for the next one)
      } else {
        lambda *= 10.0;
      }
    }
    if (!improved) return;
  }
}

// A grid point's refinement (seeds, fallback, alternatives): within seed_reach of the grid point
// (docs/method.md#seed-reach); 0: unbounded.
void ProprioceptiveLocalizer::refineLocal(const RobotData& data, Candidate& c) noexcept {
  refine(data, c, params_.seed_reach > 0.0 ? params_.seed_reach : kInf);
}

bool ProprioceptiveLocalizer::fitResidual(const RobotData& data, const Eigen::Ref<const Eigen::VectorXd>& r,
                                          const SurfacePoint& s, Eigen::Ref<Eigen::VectorXd> e,
                                          Eigen::Ref<Eigen::MatrixXd> de) noexcept {
  const int n = model_.n();
  if (data.model != &model_ || r.size() != n || !r.allFinite() || e.size() != n || de.rows() != n || de.cols() != 2 ||
      s.link < 1 || s.link > n || s.cylinder < 0 || s.cylinder >= static_cast<int>(model_.linkGeometry(s.link).size()) ||
      s.patch < -1 || s.patch > 1 || !std::isfinite(s.u) || !std::isfinite(s.v))
    return false;
  prepareLinks(data, r);
  Candidate c;
  c.s = s;
  score(data, c);
  fitResidualOf(data, c, e);
  fitJacobian(data, c, de);
  return true;
}

bool ProprioceptiveLocalizer::gridScores(const RobotData& data, const Eigen::Ref<const Eigen::VectorXd>& r,
                                         std::vector<PointScore>& scalar, std::vector<std::vector<PointScore>>& kernels) {
  if (!validInput(data, r)) return false;
  prepareLinks(data, r);
  scalar.resize(grid_.size());
  for (size_t i = 0; i < grid_.size(); ++i) {
    Candidate c;
    c.s = grid_[i];
    score(data, c);
    scalar[i] = {c.x, c.n, c.F, c.fit2};
  }
  kernels.clear();
  const int chosen = isa_;
  for (const grid_kernel::Isa isa : {grid_kernel::Isa::kNone, grid_kernel::Isa::kBaseline, grid_kernel::Isa::kAvx2}) {
    if (isa != grid_kernel::Isa::kNone && !grid_kernel::available(isa)) continue;
    isa_ = static_cast<int>(isa);
    for (auto& v : out_soa_) std::fill(v.begin(), v.end(), std::nan(""));  // (a point it does not write differs)
    scoreGrid(data, 0, grid_.size());
    auto& k = kernels.emplace_back(grid_.size());
    for (size_t i = 0; i < grid_.size(); ++i) {
      const Candidate g = gridCandidate(i);
      k[i] = {g.x, g.n, g.F, g.fit2};
    }
  }
  isa_ = chosen;
  return true;
}

bool ProprioceptiveLocalizer::validInput(const RobotData& data, const Eigen::Ref<const Eigen::VectorXd>& r) const noexcept {
  return data.model == &model_ && r.size() == model_.n() && r.allFinite() && data.pin.J.allFinite();
}

void ProprioceptiveLocalizer::fitResidualOf(const RobotData& data, const Candidate& c,
                                            Eigen::Ref<Eigen::VectorXd> e) const noexcept {
  const Eigen::Vector3d m = c.x.cross(c.F);
  for (int j = 0; j < model_.n(); ++j) {
    const auto S = data.pin.J.col(j);
    e[j] = r_[j] - (j < c.s.link ? S.head<3>().dot(c.F) + S.tail<3>().dot(m) : 0.0);
  }
}

bool ProprioceptiveLocalizer::touchable(const RobotData& data, const Candidate& c) const noexcept {
  if (insideRobot(data, c.x, c.s.link, c.s.cylinder, params_.clearance)) return false;
  if (params_.approach_length <= 0.0) return true;
  const Eigen::Vector3d back = -c.F.normalized();
  const int steps = std::max(1, static_cast<int>(std::ceil(params_.approach_length / 0.01)));
  for (int j = 1; j <= steps; ++j) {
    const Eigen::Vector3d y = c.x + back * (params_.clearance + params_.approach_length * j / steps);
    if (insideRobot(data, y, -1, -1, 0.0)) return false;
  }
  return true;
}

void ProprioceptiveLocalizer::scoreGrid(const RobotData& data, size_t begin, size_t end) noexcept {
  const size_t range = begin < first_candidate_ ? 1 : 0;
  auto& ranked = ranked_[range];
  int& n = n_ranked_[range];
  n = 0;
  if (isa_ == static_cast<int>(grid_kernel::Isa::kNone)) {  // (no exact kernel for this build: point by point)
    for (size_t i = begin; i < end; ++i) {
      Candidate c;
      c.s = grid_[i];
      score(data, c, {grid_soa_[0][i], grid_soa_[1][i], grid_soa_[2][i]}, {grid_soa_[3][i], grid_soa_[4][i], grid_soa_[5][i]});
      for (int d = 0; d < 3; ++d) {
        out_soa_[static_cast<size_t>(d)][i] = c.x[d];
        out_soa_[static_cast<size_t>(3 + d)][i] = c.n[d];
        out_soa_[static_cast<size_t>(6 + d)][i] = c.F[d];
      }
      out_soa_[9][i] = c.fit2;
    }
  } else {
    evaluated_ += static_cast<int>(end - begin);
  }
  // the kernel, link by link (the grid is ordered by link)
  for (size_t a = begin; a < end && isa_ != static_cast<int>(grid_kernel::Isa::kNone);) {
    const int k = grid_[a].link;
    size_t e = a;
    while (e < end && grid_[e].link == k) ++e;
    const pinocchio::SE3& T = data.pin.oMi[static_cast<size_t>(k)];
    const auto& H = H_[static_cast<size_t>(k - 1)];
    const auto& h = h_[static_cast<size_t>(k - 1)];
    grid_kernel::GridLink L;
    for (int r = 0; r < 3; ++r) {
      L.t[r] = T.translation()[r];
      L.h1[r] = h[r];
      L.h2[r] = h[3 + r];
      for (int c = 0; c < 3; ++c) {
        L.R[r][c] = T.rotation()(r, c);
        L.A[r][c] = H(r, c);
        L.B[r][c] = H(r, 3 + c);
        L.C[r][c] = H(3 + r, 3 + c);
      }
    }
    L.rr = rr_[static_cast<size_t>(k - 1)];
    L.rest = rest_[static_cast<size_t>(k - 1)];
    L.cos_cone = cos_cone_;
    grid_kernel::scoreGridPoints(L, {&grid_soa_[0][a], &grid_soa_[1][a], &grid_soa_[2][a], &grid_soa_[3][a], &grid_soa_[4][a], &grid_soa_[5][a]},
                    {&out_soa_[0][a], &out_soa_[1][a], &out_soa_[2][a], &out_soa_[3][a], &out_soa_[4][a], &out_soa_[5][a],
                     &out_soa_[6][a], &out_soa_[7][a], &out_soa_[8][a], &out_soa_[9][a]},
                    static_cast<int>(e - a), static_cast<grid_kernel::Isa>(isa_));
    a = e;
  }
  // the best kRanked pushes, sorted by (fit, index): i grows, so an equal fit goes after
  const double* fit2 = out_soa_[9].data();
  char* rejected = rejected_.data();
  for (size_t i = begin; i < end; ++i) {
    rejected[i] = 0;
    const double f = fit2[i];
    if (!(f < kInf) || (n == kRanked && !(f < ranked[static_cast<size_t>(n - 1)].fit2))) continue;
    int j = n < kRanked ? n++ : n - 1;
    for (; j > 0 && f < ranked[static_cast<size_t>(j - 1)].fit2; --j) ranked[static_cast<size_t>(j)] = ranked[static_cast<size_t>(j - 1)];
    ranked[static_cast<size_t>(j)] = {f, static_cast<int>(i)};
  }
}

ProprioceptiveLocalizer::Candidate ProprioceptiveLocalizer::gridCandidate(size_t i) const noexcept {
  Candidate c;
  c.s = grid_[i];
  c.x = gridX(i);
  c.n = {out_soa_[3][i], out_soa_[4][i], out_soa_[5][i]};
  c.F = {out_soa_[6][i], out_soa_[7][i], out_soa_[8][i]};
  c.fit2 = gridFit2(i);
  return c;
}

int ProprioceptiveLocalizer::bestGrid(const Eigen::Vector3d* away_from, bool lower, const Eigen::Vector3d* near,
                                      double radius, bool skip_rejected) const noexcept {
  const auto qualifies = [&](size_t i) {
    return !(skip_rejected && rejected_[i]) && !(away_from && (gridX(i) - *away_from).norm() <= params_.ambiguity_distance) &&
           !(near && (gridX(i) - *near).norm() > radius);
  };
  // the ranked pushes first, in the scan's order: the first that qualifies is the scan's answer;
  // if the ranking holds every push of the range and none qualifies, neither does any other point
  const size_t range = lower ? 1 : 0;
  for (int j = 0; j < n_ranked_[range]; ++j) {
    const size_t i = static_cast<size_t>(ranked_[range][static_cast<size_t>(j)].i);
    if (qualifies(i)) return static_cast<int>(i);
  }
  if (n_ranked_[range] < kRanked) return -1;
  int best = -1;
  double best_fit = kInf;
  const size_t begin = lower ? 0 : first_candidate_, end = lower ? first_candidate_ : grid_.size();
  for (size_t i = begin; i < end; ++i) {
    if (!(gridFit2(i) < best_fit) || !qualifies(i)) continue;
    best = static_cast<int>(i);
    best_fit = gridFit2(i);
  }
  return best;
}

const ProprioceptiveFix& ProprioceptiveLocalizer::update(const RobotData& data, const Eigen::Ref<const Eigen::VectorXd>& r,
                                                         ProprioceptiveLocalizerState& state, const ContactPoint* prior,
                                                         double prior_reach) noexcept {
  fix_ = ProprioceptiveFix{};
  evaluated_ = 0;
  if (!validInput(data, r)) {
    fix_.status = LocalizationStatus::kInvalidInput;
    state.agreeing = 0;
    state.tracking = false;
    return fix_;
  }
  prepareLinks(data, r);
  fix_.residual_norm = r_norm_;
  scoreGrid(data, first_candidate_, grid_.size());  // (the lower links' points: below, if needed)
  // multi-start: the best grid candidates at least 1.5 spacings apart, each refined; the best
  // touchable one is the fix, the best touchable one farther than ambiguity_distance from it the
  // alternative (the next grid candidates are tried if none of the seeds qualifies)
  int n_seeds = 0;
  for (int tries = 0; tries < 4 * kMaxSeeds && n_seeds < kMaxSeeds; ++tries) {
    const int i = bestGrid(nullptr, false);
    if (i < 0) break;
    rejected_[static_cast<size_t>(i)] = 1;
    bool near_seed = false;
    for (int j = 0; j < n_seeds && !near_seed; ++j)
      near_seed = (seed_grid_[static_cast<size_t>(j)] - gridX(static_cast<size_t>(i))).norm() < 1.5 * params_.spacing;
    if (near_seed) continue;
    seed_grid_[static_cast<size_t>(n_seeds)] = gridX(static_cast<size_t>(i));
    Candidate& c = seeds_[static_cast<size_t>(n_seeds++)];
    c = gridCandidate(static_cast<size_t>(i));
    refineLocal(data, c);
    if (!(std::isfinite(c.fit2) && touchable(data, c))) c.fit2 = kInf;
  }
  int b = -1;
  for (int j = 0; j < n_seeds; ++j)
    if (std::isfinite(seeds_[static_cast<size_t>(j)].fit2) && (b < 0 || seeds_[static_cast<size_t>(j)].fit2 < seeds_[static_cast<size_t>(b)].fit2)) b = j;
  Candidate best;
  bool found = b >= 0;
  if (found) best = seeds_[static_cast<size_t>(b)];
  for (int tries = 0; tries < kMaxTries && !found; ++tries) {
    const int i = bestGrid(nullptr, false);
    if (i < 0) break;
    rejected_[static_cast<size_t>(i)] = 1;
    best = gridCandidate(static_cast<size_t>(i));
    refineLocal(data, best);
    found = std::isfinite(best.fit2) && touchable(data, best);
  }
  // tracking: the previous valid fix, refined from where it was at this posture. Only a track
  // that stayed within confirm_distance of its anchor (link frame: the fix that began the track,
  // so that a track cannot creep away with a wrong explanation) is kept by the relaxed test;
  // one that the refinement carried farther is an ordinary candidate. A track whose surface
  // point is not one of this localizer's (a foreign state) is dropped.
  // the prior (fused: the camera's fix), on a candidate link; with it the track is not used
  const bool with_prior = prior && prior_reach > 0.0 && std::isfinite(prior_reach) &&
                          prior->link >= params_.min_link && prior->link <= model_.n() && prior->p_link.allFinite();
  const Eigen::Vector3d x_prior =
      with_prior ? Eigen::Vector3d(data.pin.oMi[static_cast<size_t>(prior->link)].act(prior->p_link)) : Eigen::Vector3d::Zero();
  Candidate tracked;
  bool have_track = false, stayed = false;
  if (params_.tracking && state.tracking && !with_prior) {
    const SurfacePoint& t = state.track;
    const bool usable = t.link >= params_.min_link && t.link <= model_.n() && t.cylinder >= 0 &&
                        t.cylinder < static_cast<int>(model_.linkGeometry(t.link).size()) && t.patch >= -1 &&
                        t.patch <= 1 && std::isfinite(t.u) && std::isfinite(t.v);
    if (usable) {
      tracked.s = t;
      score(data, tracked);
      refine(data, tracked, kInf);
      have_track = std::isfinite(tracked.fit2) && touchable(data, tracked);
      stayed = have_track && (data.pin.oMi[static_cast<size_t>(t.link)].actInv(tracked.x) - state.anchor).norm() <=
                                 params_.confirm_distance;
    } else {
      state.tracking = false;
    }
  }
  auto noPush = [&]() -> const ProprioceptiveFix& {
    fix_.status = LocalizationStatus::kNoForce;
    fix_.best_fit = 0.0;
    fix_.evaluated = evaluated_;
    state.agreeing = 0;
    state.tracking = false;
    return fix_;
  };
  if (!found && !have_track && !with_prior) return noPush();
  double alt = kInf;
  Candidate refined_alt;  // the grid candidate refined as the alternative, if any (its fit2: inf if none)
  refined_alt.fit2 = kInf;
  if (found) {
    for (int j = 0; j < n_seeds; ++j) {
      const Candidate& c = seeds_[static_cast<size_t>(j)];
      if (std::isfinite(c.fit2) && (c.x - best.x).norm() > params_.ambiguity_distance) alt = std::min(alt, std::sqrt(c.fit2));
    }
    // and the best grid candidate not yet refined that lies away from the fix
    for (int tries = 0; tries < kMaxTries; ++tries) {
      const int i = bestGrid(&best.x, false);
      if (i < 0 || !(std::sqrt(gridFit2(static_cast<size_t>(i))) < alt)) break;
      rejected_[static_cast<size_t>(i)] = 1;
      Candidate c = gridCandidate(static_cast<size_t>(i));
      refineLocal(data, c);
      if ((c.x - best.x).norm() <= params_.ambiguity_distance || !std::isfinite(c.fit2) || !touchable(data, c)) continue;
      if (c.fit2 < best.fit2) {  // better than the seeds' best: it is the fix, and that the alternative
        alt = std::sqrt(best.fit2);
        refined_alt = best;
        best = c;
      } else {
        alt = std::min(alt, std::sqrt(c.fit2));
        refined_alt = c;
      }
      break;
    }
  }
  // The track is kept while no candidate explains r better by ambiguity_gap: it is the fix, and
  // the update's best, if distinct from it, the alternative. (In the track's basin the track is
  // kept even when the update's best is a little better: near a joint that point can lie on the
  // neighbouring link.) Otherwise the update's answer stands, with the track as one more
  // alternative.
  const double tol = params_.fit_tolerance + params_.fit_ratio * r_norm_;  // what a fix may leave unexplained
  bool use_track = false;
  fix_.best_fit = found ? std::sqrt(best.fit2) : kInf;
  if (have_track) {
    const double fit_t = std::sqrt(tracked.fit2), fit_b = found ? std::sqrt(best.fit2) : kInf;
    fix_.best_fit = std::min(fit_b, fit_t);
    const bool distinct = !found || (tracked.x - best.x).norm() > params_.ambiguity_distance;
    // (a track that no longer explains r gives way to an update's best that does)
    if (stayed && (!found || (fit_t < fit_b + params_.ambiguity_gap && (fit_t <= tol || fit_b > tol)))) {
      use_track = true;
      if (found && distinct) alt = fit_b;
      best = tracked;
    } else if (!found) {
      best = tracked;  // a track that moved, and the only candidate: tested as a fresh fix
    } else if (distinct) {
      alt = std::min(alt, fit_t);
    }
  }
  // The prior (fused: the camera's fix) places the push within prior_reach of it: the update's
  // best if it lies there, else the best grid point there, refined, unless the update's best
  // explains r better by ambiguity_gap (the residual then contradicts the camera, and the
  // update's answer stands). The camera rules out the alternatives outside prior_reach; those
  // inside it are searched as without a prior (below), and the fix is still confirmed.
  bool use_prior = false;
  if (with_prior) {
    if (found && (best.x - x_prior).norm() <= prior_reach) {
      use_prior = true;
    } else {
      // the best push already refined inside the gate (a seed, the alternative), or the best
      // grid point there, refined
      Candidate c;
      c.fit2 = kInf;
      for (int j = 0; j < n_seeds; ++j) {
        const Candidate& sj = seeds_[static_cast<size_t>(j)];
        if (sj.fit2 < c.fit2 && (sj.x - x_prior).norm() <= prior_reach) c = sj;
      }
      if (refined_alt.fit2 < c.fit2 && (refined_alt.x - x_prior).norm() <= prior_reach) c = refined_alt;
      const int g = bestGrid(nullptr, false, &x_prior, prior_reach, false);
      if (g >= 0) {
        Candidate cg = gridCandidate(static_cast<size_t>(g));
        rejected_[static_cast<size_t>(g)] = 1;
        refine(data, cg, prior_reach);
        if (std::isfinite(cg.fit2) && (cg.x - x_prior).norm() <= prior_reach && cg.fit2 < c.fit2 && touchable(data, cg)) c = cg;
      }
      const double fit_p = std::sqrt(c.fit2), fit_b = found ? std::sqrt(best.fit2) : kInf;
      if (std::isfinite(c.fit2) && (!found || (fit_p < fit_b + params_.ambiguity_gap && (fit_p <= tol || fit_b > tol)))) {
        best = c;  // (best_fit takes it below)
        use_prior = true;
      }
    }
  }
  if (use_prior) {
    // the distinct alternatives inside prior_reach: the seeds there, and the best grid point
    // there not yet refined (if it refines to a better push, that is the fix)
    alt = kInf;
    auto inside = [&](const Candidate& c) {
      return std::isfinite(c.fit2) && (c.x - best.x).norm() > params_.ambiguity_distance && (c.x - x_prior).norm() <= prior_reach;
    };
    for (int j = 0; j < n_seeds; ++j)
      if (inside(seeds_[static_cast<size_t>(j)])) alt = std::min(alt, std::sqrt(seeds_[static_cast<size_t>(j)].fit2));
    if (inside(refined_alt)) alt = std::min(alt, std::sqrt(refined_alt.fit2));
    for (int tries = 0; tries < kMaxTries; ++tries) {
      const int i = bestGrid(&best.x, false, &x_prior, prior_reach);
      if (i < 0 || !(std::sqrt(gridFit2(static_cast<size_t>(i))) < alt)) break;
      rejected_[static_cast<size_t>(i)] = 1;
      Candidate c = gridCandidate(static_cast<size_t>(i));
      refineLocal(data, c);
      if ((c.x - best.x).norm() <= params_.ambiguity_distance || (c.x - x_prior).norm() > prior_reach ||
          !std::isfinite(c.fit2) || !touchable(data, c))
        continue;
      if (c.fit2 < best.fit2) {
        alt = std::sqrt(best.fit2);
        best = c;
      } else {
        alt = std::min(alt, std::sqrt(c.fit2));
      }
      break;
    }
    fix_.best_fit = std::min(fix_.best_fit, std::sqrt(best.fit2));
  }
  if (!found && !have_track && !use_prior) return noPush();
  // A push on links 1-3 is an alternative the grid never holds: with at most 3 equations for 5
  // unknowns, such a push generically explains r_1..r_3 (not always: at q2 = 0 on the LWR4 axes 1
  // and 3 line up; refusing there is conservative), and leaves r_4..r_n unexplained.
  // So |r_4..n| is that alternative's fit, and a residual it explains about as well as the fix
  // is ambiguous: those links cannot be localized, and the arm must not engage on them.
  // This alternative is never resolved by the track.
  double alt_low = r.size() > kUnderdeterminedLinks ? r.tail(r.size() - kUnderdeterminedLinks).norm() : kInf;
  if (use_prior) {  // (the camera rules them out unless its fix lies within prior_reach of them)
    bool near_upper = false;
    for (int k = 1; k <= std::min<int>(static_cast<int>(kUnderdeterminedLinks), model_.n()) && !near_upper; ++k)
      near_upper = model_.linkGeometry(k).empty() || distanceToLink(data, k, x_prior) <= prior_reach;  // (no geometry: near)
    if (!near_upper) alt_low = kInf;
  }
  // A push on the links below min_link that have 4 or more equations (link 4 by default: 4
  // equations for 5 unknowns, a curve of solutions) is searched: the best of their grid points
  // that lies away from the fix, refined, touchable. It is never a fix, only this alternative.
  // Its fit is at least |r_min_link..n| (what those links cannot produce), so it is searched only
  // when that bound could make a fix ambiguous: not when the fix fails on force or fit anyway,
  // nor when the bound already leaves ambiguity_gap (the status is the same either way; only
  // alternative_fit may then report a larger alternative).
  const double lower_bound = first_candidate_ > 0 ? std::sqrt(rest_[static_cast<size_t>(params_.min_link - 2)]) : kInf;
  const double fit_now = std::sqrt(best.fit2);
  // (with a prior: only its points within prior_reach of the prior)
  const bool search_lower = first_candidate_ > 0 && best.F.norm() >= params_.min_force && fit_now <= tol &&
                            lower_bound - fit_now < params_.ambiguity_gap && lower_bound < alt_low;
  if (search_lower) scoreGrid(data, 0, first_candidate_);
  const Eigen::Vector3d* near = use_prior ? &x_prior : nullptr;
  for (int tries = 0; tries < kMaxTries && search_lower; ++tries) {
    const int i = bestGrid(&best.x, true, near, prior_reach);
    if (i < 0 || !(std::sqrt(gridFit2(static_cast<size_t>(i))) < alt_low)) break;
    rejected_[static_cast<size_t>(i)] = 1;
    Candidate c = gridCandidate(static_cast<size_t>(i));
    refineLocal(data, c);
    if ((c.x - best.x).norm() <= params_.ambiguity_distance || (near && (c.x - *near).norm() > prior_reach) ||
        !std::isfinite(c.fit2) || !touchable(data, c))
      continue;
    alt_low = std::sqrt(c.fit2);
    break;
  }
  fix_.contact = {best.s.link, data.pin.oMi[static_cast<size_t>(best.s.link)].actInv(best.x)};
  fix_.point = best.x;
  fix_.normal = best.n;
  fix_.F = best.F;
  fix_.fitted = true;
  fix_.fit = std::sqrt(best.fit2);
  fix_.alternative_fit = std::min(alt, alt_low);
  fix_.evaluated = evaluated_;
  fix_.from_prior = use_prior;
  // a fresh fix needs its alternatives worse by ambiguity_gap; a tracked one, none better by it
  const double gap = use_track ? -params_.ambiguity_gap : params_.ambiguity_gap;
  if (best.F.norm() < params_.min_force)
    fix_.status = LocalizationStatus::kNoForce;
  else if (fix_.fit > tol)  // (unlocalizable if a push below min_link explains r: it may be there)
    fix_.status = alt_low <= tol ? LocalizationStatus::kUnlocalizable : LocalizationStatus::kUnexplained;
  else if (alt_low - fix_.fit < params_.ambiguity_gap)  // (reported first: the push may be where no point can be fixed)
    fix_.status = LocalizationStatus::kUnlocalizable;
  else if (alt - fix_.fit < gap)
    fix_.status = LocalizationStatus::kAmbiguous;
  else
    fix_.status = LocalizationStatus::kConfirming;
  // the continuation of a confirmed fix (it stayed within confirm_distance) is valid at once
  if (fix_.status == LocalizationStatus::kConfirming && use_track) fix_.status = LocalizationStatus::kValid;
  if (fix_.status == LocalizationStatus::kConfirming) {
    const bool agrees = state.agreeing > 0 && state.last.link == fix_.contact.link &&
                        (state.last.p_link - fix_.contact.p_link).norm() <= params_.confirm_distance;
    state.agreeing = agrees ? state.agreeing + 1 : 1;
    state.last = fix_.contact;
    state.last_point = fix_.point;
    if (state.agreeing >= params_.confirm_updates) fix_.status = LocalizationStatus::kValid;
  } else if (!fix_.valid()) {
    state.agreeing = 0;
  }
  if (fix_.valid()) {
    state.agreeing = std::max(state.agreeing, params_.confirm_updates);
    state.last = fix_.contact;
    state.last_point = fix_.point;
    state.tracking = params_.tracking;
    if (!use_track) state.anchor = fix_.contact.p_link;
    state.track = best.s;
    state.track_misses = 0;
    fix_.tracked = use_track;
  } else if (state.tracking &&
             (fix_.status == LocalizationStatus::kNoForce || ++state.track_misses > params_.track_updates)) {
    state.tracking = false;  // the push is gone, or the track was lost for too long
  }
  return fix_;
}

}  // namespace hfvc
