// hfvc — localization stage without a camera: the touched link k, the contact point p_c on its
// surface and the force F, from the residual r alone (docs/method.md#proprioceptive).
//
// A single point force F at p on link k gives r = J_k^T [F; p x F] (J_k: link k's 6 x n world
// Jacobian, columns k+1..n zero). For each candidate point p on the links' collision surfaces,
// F(p) is the least-squares force and fit(p) = |r - J_p^T F(p)| [N m] what it leaves unexplained:
//   1. every candidate of a precomputed surface grid is scored (F must point into the surface,
//      within cone_angle of the inward normal);
//   2. the best ones are refined on their cylinders' surfaces (Levenberg-Marquardt, to
//      refine_tolerance; with seed_reach > 0, within seed_reach of the grid point);
//   3. the best refined point is checked: not inside another link, and its approach (the hand
//      lies along -F) not blocked by the robot; otherwise the next candidate is taken;
//   4. the best distinct alternative (farther than ambiguity_distance) is refined too, and, with
//      lower_alternatives, the best point of link 4 (the links below min_link with >= 4 joints),
//      an alternative only, when its fit (>= |r_min_link..n|) could make the fix ambiguous.
// The fix is valid when |F| >= min_force, the fit explains r (fit <= fit_tolerance +
// fit_ratio |r|), the alternative is clearly worse (by ambiguity_gap), and the same answer held
// for confirm_updates updates. With `tracking`, a valid fix is then followed: each update also
// refines from it, and keeps it (valid at once) if it stayed within confirm_distance of where the
// track began and no candidate explains r better by ambiguity_gap: the hysteresis of a tracker, in which the
// previous fix resolves a near-ambiguity that appears later. The track survives track_updates
// updates without a valid fix, and ends when the push falls below min_force (or on invalid
// input, or with no candidate). Identifiability: k equations for 5 unknowns (F and 2 surface
// coordinates), so a link needs k >= 5 joints before it (min_link); on k = 5 nothing is left to
// check the fit with, and on k >= 6 the spare equations detect a second contact.
//
// With a prior (fused: the camera's point), the alternatives farther than prior_reach from it are
// ruled out, and the best push within it is the fix unless a push elsewhere explains r better by
// ambiguity_gap (docs/method.md#fused).
//
// Model/data: the parameters and the grid are constant after construction; update() writes only
// the preallocated workspace and the caller's state. No allocation, no exception, bounded time
// (the grid size is fixed at construction).
#pragma once

#include "hfvc/common/params.hpp"
#include "hfvc/model/robot_model.hpp"

#include <Eigen/Core>

#include <array>
#include <string>
#include <vector>

namespace hfvc {

struct ProprioceptiveLocalizerParams {
  int min_link = 5;                 ///< candidates: links min_link..n
  double spacing = 0.025;           ///< [m] surface grid spacing
  double refine_tolerance = 5e-4;   ///< [m]
  double cone_angle = 1.4;          ///< [rad] F within this of the inward normal
  double min_force = 3.0;           ///< [N]
  double fit_tolerance = 0.1;       ///< [N m]
  double fit_ratio = 0.01;
  double ambiguity_distance = 0.04; ///< [m]
  double ambiguity_gap = 0.15;      ///< [N m]
  double clearance = 0.005;         ///< [m]
  double approach_length = 0.08;    ///< [m]
  int confirm_updates = 5;
  double confirm_distance = 0.02;   ///< [m]
  bool tracking = false;
  int track_updates = 50;
  double seed_reach = 0.0;          ///< [m] 0: unbounded
  bool lower_alternatives = true;

  template <class V>
  static void describe(V& v) {
    using P = ProprioceptiveLocalizerParams;
    v(&P::min_link, {"min_link", "", within(1, 1000), "candidate links min_link..n (at most n); a link with fewer than 5 joints before it cannot fix a point (docs/method.md#proprioceptive)"});
    v(&P::spacing, {"spacing", "m", within(0.01, 0.2), "spacing of the candidate grid on the collision surfaces; the cost grows as 1/spacing^2 (LWR4 links 5-7: 306 points, 2.5-4 us at 0.025, vectorized, and 186 on link 4 scored only when lower_alternatives needs them; ~1900 at 0.01)"});
    v(&P::refine_tolerance, {"refine_tolerance", "m", within(1e-5, 0.05), "the refinement on the surface stops at this step"});
    v(&P::cone_angle, {"cone_angle", "rad", above(0, 1.5707963267948966), "a candidate's force must lie within this angle of its inward surface normal (a push)"});
    v(&P::min_force, {"min_force", "N", above(0, 1e4), "no fix below this |F|"});
    v(&P::fit_tolerance, {"fit_tolerance", "N m", within(0, 1e4), "a fix must leave |r - J_c^T F| <= fit_tolerance + fit_ratio |r| (else: no single contact explains r)"});
    v(&P::fit_ratio, {"fit_ratio", "", within(0, 1), "the share of |r| a fix may leave unexplained, on top of fit_tolerance"});
    v(&P::ambiguity_distance, {"ambiguity_distance", "m", above(0, 10), "alternatives farther than this from the fix are distinct contacts"});
    v(&P::ambiguity_gap, {"ambiguity_gap", "N m", within(0, 1e4), "the best distinct alternative must leave at least this much more unexplained (else no fix: ambiguous, or unlocalizable when the alternative is a push on links 1-3 or on a searched link 4)"});
    v(&P::clearance, {"clearance", "m", within(0, 0.1), "a point inside or within this of another link's (or cylinder's) surface is not touchable"});
    v(&P::approach_length, {"approach_length", "m", within(0, 1), "the hand's approach, along -F from the point, must be free of the robot for this long"});
    v(&P::confirm_updates, {"confirm_updates", "", within(1, 100000), "a fix is valid after this many consecutive updates agree (same link, within confirm_distance)"});
    v(&P::confirm_distance, {"confirm_distance", "m", above(0, 1), "consecutive fixes closer than this agree"});
    v(&P::tracking, {"tracking", "", {}, "after a valid fix, refine from it in each update and keep it (valid at once) while it stays within confirm_distance of where the track began and no candidate explains r better by ambiguity_gap: a near-ambiguity that appears later is resolved by the previous fix; false (the default): every fix must be unambiguous and confirmed on its own. Off by default: it keeps a wrong first fix too (docs/method.md#tracking)"});
    v(&P::seed_reach, {"seed_reach", "m", within(0, 10), "the refinement of a grid point (the seeds, the fallback, the alternatives; not the track) stays within this distance of it; 0 (the default): unbounded. A bound finds alternatives that an unbounded descent runs past: fewer wrong fixes, more refusals (docs/method.md#seed-reach)"});
    v(&P::lower_alternatives, {"lower_alternatives", "", {}, "search the links below min_link that have 4 or more joints before them (link 4 with min_link 5) for a push that explains r as well as the fix: they cannot fix a point, but a push there must not be taken for one on the candidate links (measured: 63 of 500 random link-4 pushes were, without it); false: assume nobody touches them, which gives more fixes on link 5 (docs/method.md#lower-links)"});
    v(&P::track_updates, {"track_updates", "", within(0, 100000), "a track survives this many consecutive updates without a valid fix (unexplained, ambiguous, unlocalizable, moved off the tracked point) and resumes if the tracked point explains r again; a push below min_force ends it at once"});
  }
  /// Throws ConfigError naming `at` + the key; min_link must be at most n.
  void validate(int n, const std::string& at = "proprioceptive.") const;
};

/// Why the last update gave no fix (kValid: it did).
enum class LocalizationStatus {
  kValid = 0,
  kNoForce = 1,      ///< |F| < min_force at the best candidate, or no candidate pushes
  kUnexplained = 2,  ///< no single push explains r (two contacts, a contact on a link without geometry or outside the cone, ...)
  kAmbiguous = 3,    ///< a distinct alternative on the candidate links explains r about as well
  kConfirming = 4,   ///< a good fix, not yet confirmed by confirm_updates updates
  kInvalidInput = 5, ///< r or the state not finite, or a wrong size
  kUnlocalizable = 6, ///< a push on a link that cannot fix a point (links 1-3; link 4 with lower_alternatives) explains r about as well as the fix, or (links 1-3) within the fit tolerance where no candidate does: it may be there
};
const char* localizationStatusName(LocalizationStatus s);

/// One update's result.
struct ProprioceptiveFix {
  LocalizationStatus status = LocalizationStatus::kNoForce;
  bool valid() const { return status == LocalizationStatus::kValid; }
  ContactPoint contact;                                 ///< link k and p_c, link frame [m]
  Eigen::Vector3d point = Eigen::Vector3d::Zero();      ///< p_c, world [m]
  Eigen::Vector3d normal = Eigen::Vector3d::Zero();     ///< outward surface normal there, world
  Eigen::Vector3d F = Eigen::Vector3d::Zero();          ///< least-squares force there, world [N]
  bool fitted = false;          ///< a push was scored (else: invalid input, or no candidate pushes; fit is 0)
  double fit = 0.0;             ///< |r - J_c^T F| [N m] of that push
  double residual_norm = 0.0;   ///< |r| [N m]
  double alternative_fit = 0.0; ///< fit of the best distinct alternative found [N m] (inf: none; the link-4 search runs only when it could decide the status)
  bool tracked = false;         ///< the fix continues the track (the last valid fix, refined), which the update's best did not displace
  double best_fit = 0.0;        ///< the smallest fit of any push scored this update [N m] (= fit, unless the track or the prior's push was kept)
  bool from_prior = false;      ///< the prior placed the fix (within prior_reach of it), and ruled out the alternatives outside that
  int evaluated = 0;            ///< candidate (fit) evaluations this update; the refinement's analytic derivatives are not counted
};

struct ProprioceptiveLocalizerState;

class ProprioceptiveLocalizer {
 public:
  /// Validates and builds the candidate grid (allocates). Throws ConfigError if the parameters
  /// are out of range or no candidate link has collision geometry. `model` must outlive this.
  ProprioceptiveLocalizer(const RobotModel& model, ProprioceptiveLocalizerParams params);

  /// One update. `data`: after computeDynamics at the current q (its placements and world
  /// joint Jacobians are read). r: the residual (size n) [N m]. No allocation, never throws.
  ///
  /// `prior` (optional; localization.source fused: the camera's point, the mean of its fixes): an independent
  /// estimate of where the push is, trusted to within `prior_reach` [m] (world). The best push
  /// within prior_reach of it is the fix unless a push elsewhere explains r better by
  /// ambiguity_gap. The alternatives farther than prior_reach from it (on any link, links 1-3
  /// included when the prior is farther than that from them) are ruled out; those within it are
  /// searched and judged as without a prior, and the fix is confirmed as usual
  /// (docs/method.md#fused). With a prior the track is not used. A prior on a link outside
  /// min_link..n, not finite, or with prior_reach <= 0 is ignored.
  const ProprioceptiveFix& update(const RobotData& data, const Eigen::Ref<const Eigen::VectorXd>& r,
                                  ProprioceptiveLocalizerState& state, const ContactPoint* prior = nullptr,
                                  double prior_reach = 0.0) noexcept;

  const ProprioceptiveFix& fix() const { return fix_; }
  const ProprioceptiveLocalizerParams& params() const { return params_; }
  /// Grid points on the candidate links (min_link..n), and on the links below min_link searched
  /// as alternatives only (link 4 with the default min_link 5).
  int candidates() const { return static_cast<int>(grid_.size() - first_candidate_); }
  int lowerAlternatives() const { return static_cast<int>(first_candidate_); }

  /// A point on a link's collision surface: cylinder c of link k, on its side (u = angle,
  /// v = height) or a cap (u, v = x, y on the cap).
  struct SurfacePoint {
    int link = 0, cylinder = 0, patch = 0;  ///< patch 0: side, +1: top cap, -1: bottom cap
    double u = 0.0, v = 0.0;
  };
  /// Position and outward normal (link frame) of a surface point (clamped onto its patch).
  void surface(const SurfacePoint& s, Eigen::Vector3d& p_link, Eigen::Vector3d& n_link) const;
  /// The grid, alternatives-only points first (for tests and the accuracy study).
  const std::vector<SurfacePoint>& grid() const { return grid_; }
  /// The fit's residual e = r - J_p^T F(p) [N m] at surface point s (F(p): the least-squares force
  /// there, not restricted to pushes) and its derivative along the refinement's two coordinates
  /// (metres; the side's u as arc length R u), as the refinement uses them; for the consistency
  /// test against finite differences. e: size n, de: n x 2. `data` as for update(). Returns false
  /// (e, de untouched) for an invalid link, cylinder or input. It overwrites the update's
  /// workspace (the next update() rebuilds it): not concurrently with update().
  bool fitResidual(const RobotData& data, const Eigen::Ref<const Eigen::VectorXd>& r, const SurfacePoint& s,
                   Eigen::Ref<Eigen::VectorXd> e, Eigen::Ref<Eigen::MatrixXd> de) noexcept;
  /// A scored surface point: world position and outward normal, the least-squares force there
  /// and the squared fit [N^2 m^2] (infinity: not a push).
  struct PointScore {
    Eigen::Vector3d x = Eigen::Vector3d::Zero(), n = Eigen::Vector3d::Zero(), F = Eigen::Vector3d::Zero();
    double fit2 = 0.0;
  };
  /// Every grid point's score at this posture and residual, as the refinement scores a point
  /// (into `scalar`) and as update() can score the grid (into `kernels`: point by point, as where
  /// the build has no exact kernel; then the vectorized kernel once per instruction set this
  /// processor runs, the x86-64 baseline and AVX2 if available),
  /// all in grid() order; for the consistency test (LocalizeGrid.TheGridKernelScoresAsTheRefinementDoes).
  /// Resizes the vectors (allocates: not for the cycle) and overwrites the update's workspace,
  /// like fitResidual. Returns false (vectors untouched) for an invalid input.
  bool gridScores(const RobotData& data, const Eigen::Ref<const Eigen::VectorXd>& r, std::vector<PointScore>& scalar,
                  std::vector<std::vector<PointScore>>& kernels);
  /// Signed distance [m] from a world point to link k's surface at the posture in `data`.
  double distanceToLink(const RobotData& data, int k, const Eigen::Vector3d& x) const;
  /// True if x (world) is inside or within `margin` of any link other than `except_link`'s
  /// cylinder `except_cylinder` (-1: every cylinder of except_link is excluded as well).
  bool insideRobot(const RobotData& data, const Eigen::Vector3d& x, int except_link, int except_cylinder,
                   double margin) const;

 private:
  struct Candidate {  ///< one scored surface point
    SurfacePoint s;
    Eigen::Vector3d x = Eigen::Vector3d::Zero(), n = Eigen::Vector3d::Zero(), F = Eigen::Vector3d::Zero();
    double fit2 = 0.0;  ///< squared fit; infinity: not a push
  };
  /// The model's data, r of size n, r and the joint Jacobians finite.
  bool validInput(const RobotData& data, const Eigen::Ref<const Eigen::VectorXd>& r) const noexcept;
  void prepareLinks(const RobotData& data, const Eigen::Ref<const Eigen::VectorXd>& r) noexcept;
  void score(const RobotData& data, Candidate& c) noexcept;
  void score(const RobotData& data, Candidate& c, const Eigen::Vector3d& p_link, const Eigen::Vector3d& n_link) noexcept;
  /// The fit's residual e = r - J_p^T F(p) of a scored candidate (size n), as the refinement uses it.
  void fitResidualOf(const RobotData& data, const Candidate& c, Eigen::Ref<Eigen::VectorXd> e) const noexcept;
  /// d e / d(u, v) of the fit's residual e = r - J_p^T F(p) at a scored candidate (n x 2).
  void fitJacobian(const RobotData& data, const Candidate& c, Eigen::Ref<Eigen::MatrixXd> Je) const noexcept;
  /// d p_link / d(u, v) of surface(), in metres (the side's u as arc length).
  void surfaceTangents(const SurfacePoint& s, Eigen::Vector3d& du_link, Eigen::Vector3d& dv_link) const noexcept;
  /// Refines a scored candidate (its x, F and fit2 those of its surface point) in place.
  void refine(const RobotData& data, Candidate& c, double reach) noexcept;
  void refineLocal(const RobotData& data, Candidate& c) noexcept;
  void wrap(SurfacePoint& s) const noexcept;
  bool touchable(const RobotData& data, const Candidate& c) const noexcept;
  /// The best grid point not yet rejected (skip_rejected): of the candidate links, or (lower) of
  /// the links below min_link searched as alternatives only; away_from: farther than
  /// ambiguity_distance from it; near: within radius of it.
  int bestGrid(const Eigen::Vector3d* away_from, bool lower, const Eigen::Vector3d* near = nullptr, double radius = 0.0,
               bool skip_rejected = true) const noexcept;
  /// Scores grid points [begin, end), clears their rejection and ranks the best of them.
  void scoreGrid(const RobotData& data, size_t begin, size_t end) noexcept;

  const RobotModel& model_;
  ProprioceptiveLocalizerParams params_;
  std::vector<SurfacePoint> grid_;  ///< [0, first_candidate_): links lower_link_..min_link-1, alternatives only
  size_t first_candidate_ = 0;
  std::array<std::vector<double>, 6> grid_soa_;  ///< the grid's points and outward normals (link frame), by coordinate (p x y z, n x y z)
  std::array<std::vector<double>, 10> out_soa_;  ///< the kernel's x, n, F (by coordinate) and fit2 per grid point
  int isa_ = -1;  ///< the kernel's instruction set (grid_kernel::Isa), the fastest this processor runs; -1: none
  std::vector<std::vector<Eigen::Isometry3d>> inv_pose_;  ///< per link (index k): cylinder <- link
  std::vector<Eigen::Vector3d> bound_c_;                  ///< per link: bounding sphere centre (link frame)
  std::vector<double> bound_r_;                           ///< and radius [m] (< 0: no geometry)
  /// Grid point i as scored in this update (the kernel's outputs): a candidate, its position, its fit.
  Candidate gridCandidate(size_t i) const noexcept;
  Eigen::Vector3d gridX(size_t i) const noexcept { return {out_soa_[0][i], out_soa_[1][i], out_soa_[2][i]}; }
  double gridFit2(size_t i) const noexcept { return out_soa_[9][i]; }
  std::vector<char> rejected_;
  /// The best kRanked pushes of a range of the grid (0: the candidate links, 1: the links searched
  /// as alternatives only), by fit and then index: the order in which bestGrid's scan meets them,
  /// so that it reads them here first and scans the grid only when none of them qualifies.
  struct Ranked {
    double fit2 = 0.0;
    int i = 0;
  };
  static constexpr int kRanked = 32;
  std::array<std::array<Ranked, kRanked>, 2> ranked_{};
  std::array<int, 2> n_ranked_{};
  std::vector<Candidate> seeds_;            ///< the refined starting points
  std::vector<Eigen::Vector3d> seed_grid_;  ///< their grid positions (world)
  // per link k (index k-1): H = B^T B, h = B^T r with B = J_k^T (rows 1..k), rr = |r_1..k|^2,
  // and rest = |r_{k+1..n}|^2 (what link k's contact cannot produce)
  std::vector<Eigen::Matrix<double, 6, 6>> H_;
  std::vector<Eigen::Matrix<double, 6, 1>> h_;
  std::vector<double> rr_, rest_;
  double r_norm_ = 0.0, cos_cone_ = 0.0;
  Eigen::VectorXd r_, e0_;  ///< the residual; the refinement's fit residual at its current point
  Eigen::MatrixXd Je_;           ///< n x 2 their derivatives (analytic)
  ProprioceptiveFix fix_;
  int evaluated_ = 0;
};

/// The localizer's history (explicit state): the previous answer, how long it has held, and the
/// valid fix being tracked.
struct ProprioceptiveLocalizerState {
  ContactPoint last;
  Eigen::Vector3d last_point = Eigen::Vector3d::Zero();
  int agreeing = 0;
  bool tracking = false;                        ///< a valid fix is being tracked
  ProprioceptiveLocalizer::SurfacePoint track;  ///< its surface point, as last valid
  Eigen::Vector3d anchor = Eigen::Vector3d::Zero();  ///< where the track began (link frame) [m]
  int track_misses = 0;                         ///< consecutive updates without a valid fix, while tracking
};

}  // namespace hfvc
