// hfvc benchmarks (Google Benchmark). Everything is built in the fixtures; only the call is
// timed. Run them through scripts/bench.sh, which prints one table (docs/performance.md).
//
//   BM_Update/<link>/<cd>   one engaged Pipeline::update() on the LWR4, contact on link 6 or 7;
//                           cd = 1: the central-difference residual (one more RNEA pass)
//   BM_Floor/<link>         the Pinocchio computations no cycle can avoid, same state
//   BM_CentralCoriolis/<v>  the central-difference residual's extra pass: v = 0 the Coriolis
//                           matrix, v = 1 C dq by RNEA (what the residual uses)
//   BM_UpdateExtensions/<v> BM_Update/7/1 with the extensions on (experiment 2's residual):
//                           v = 1 the gravity fit (load and scale: Pinocchio's torque regressor
//                           every cycle), 2 K_PN 5 and K_JL 100 through the kinematic projector,
//                           3 both; v = 0 none (the same as BM_Update/7/1, in the same run)
//   BM_Latency/<link>       10^5 individually timed update() calls interleaved with 10^5 floor
//                           calls: median, p99, p99.9 of update, and the median-to-median ratio
//   BM_UpdateChain/<n>      update() on a generated serial chain of n joints, contact on link n
//   BM_FloorChain/<n>       the floor on the same chain
//   BM_ProprioceptiveLocalize/<k>/<tracking>/<reach_mm>  one camera-free localization update,
//                           a push on link k (LWR4); k = 0: nobody touches (r = 0: the grid is
//                           scored, nothing refined); tracking 1: each push already tracked (its
//                           own state, warmed up), so the track is refined as well; reach_mm:
//                           seed_reach in mm (0: unbounded, the default); lower: link 4
//                           searched as an alternative (1, the default); prior: 1 fused, the
//                           camera's fix (the true point moved 15 mm) is the prior
//   BM_ProprioceptiveLatency/<prior>  10^5 individually timed localizer updates over 1024 noisy
//                           pushes on links 4-7 (one each, cycled): median, p99, p99.9 and max,
//                           and the most fit evaluations any update made with its time
//   BM_PlantStep            one period of experiment 2's MuJoCo plant alone (step and readings)
//   BM_SimulateExperiment2  the realistic experiment 2 (43.5 s simulated), logging included (npy, csv)
//
// The engaged state is static and self-consistent: the arm is at rest at q, a force F acts at
// the contact, and the measured joint torques hold it there (tau_msr = g - J^T F). The
// residual converges to J^T F, the estimate to F, and every timed call runs the whole chain
// (model, observer, estimator, frame, hybrid law, supervisor) in Mode::kEngaged.
#include "hfvc/localization/proprioceptive_localizer.hpp"
#include "hfvc/pipeline.hpp"
#include "hfvc/plant/mujoco_plant.hpp"
#include "hfvc/sim/contact_sampler.hpp"
#include "hfvc/sim/experiment.hpp"

#include <benchmark/benchmark.h>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/algorithm/rnea.hpp>

#include <algorithm>
#include <random>
#include <chrono>
#include <optional>
#include <cstdio>
#include <fstream>
#include <memory>
#include <sstream>
#include <stdexcept>

using namespace hfvc;

namespace {

const std::string kRoot = HFVC_SOURCE_DIR;

// A serial chain of n revolute joints, axes alternating z / y, 0.12 m links of 1 kg.
std::string chainUrdf(int n) {
  const std::string path = "/tmp/hfvc_bench_chain_" + std::to_string(n) + ".urdf";
  std::ostringstream u;
  u << "<?xml version=\"1.0\"?>\n<robot name=\"chain" << n << "\">\n<link name=\"base\"/>\n";
  for (int k = 1; k <= n; ++k) {
    u << "<link name=\"l" << k << "\"><inertial><origin xyz=\"0 0 0.06\"/><mass value=\"1.0\"/>"
      << "<inertia ixx=\"0.002\" iyy=\"0.002\" izz=\"0.0005\" ixy=\"0\" ixz=\"0\" iyz=\"0\"/></inertial>"
      << "<collision><origin xyz=\"0 0 0.06\"/><geometry><cylinder radius=\"0.03\" length=\"0.12\"/></geometry>"
      << "</collision></link>\n"
      << "<joint name=\"j" << k << "\" type=\"revolute\"><parent link=\"" << (k == 1 ? std::string("base") : "l" + std::to_string(k - 1))
      << "\"/><child link=\"l" << k << "\"/><origin xyz=\"0 0 " << (k == 1 ? 0.0 : 0.12) << "\"/>"
      << "<axis xyz=\"" << (k % 2 ? "0 0 1" : "0 1 0") << "\"/>"
      << "<limit lower=\"-3\" upper=\"3\" effort=\"1000\" velocity=\"10\"/></joint>\n";
  }
  u << "</robot>\n";
  std::ofstream(path) << u.str();
  return path;
}

struct EngagedRig {
  RobotModel model;
  ContactPoint contact;
  Eigen::VectorXd q;
  Eigen::Vector3d F;
  std::unique_ptr<Pipeline> pipe;
  Measurements meas;
  ControlReference ref;
  RobotData floor_data;
  Eigen::LLT<Eigen::MatrixXd> floor_llt;
  Eigen::Matrix<double, 6, Eigen::Dynamic> floor_J;

  EngagedRig(RobotModel m, ContactPoint c, Eigen::VectorXd q0, Eigen::Vector3d force,
             ObserverVelocity velocity = ObserverVelocity::kMeasured, int extensions = 0)
      : model(std::move(m)), contact(c), q(std::move(q0)), F(force), floor_data(model),
        floor_llt(model.n()), floor_J(6, model.n()) {
    const int n = model.n();
    PipelineParams p = PipelineParams::defaults(n);
    p.observer.velocity = velocity;
    if (extensions & 1) {  // the gravity fit (docs/method.md#gravity-fit)
      p.observer.gravity_fit.load = true;
      p.observer.gravity_fit.scale = true;
    }
    if (extensions & 2) {  // both null-space terms, kinematic projector (docs/method.md#null-space-projection)
      p.control.K_PN.setConstant(5.0);
      p.control.K_JL = 100.0;
      p.control.posture_projection = PostureProjection::kKinematic;
    }
    pipe = std::make_unique<Pipeline>(model, p, 1e-3);
    RobotData d(model);
    computeDynamics(model, d, q, Eigen::VectorXd::Zero(n));
    computeContactKinematics(model, d, contact);
    meas.resize(n);
    meas.q = q;
    meas.dq.setZero();
    meas.g_robot = d.g;
    meas.tau_msr = d.g;  // no contact during the tare
    for (int k = 0; k < 300; ++k) pipe->update(meas, ref);
    meas.contact = contact;
    meas.contact_valid = true;
    meas.tau_msr = d.g - d.J_c.transpose() * F;  // at rest against F
    for (int k = 0; k < 1500; ++k) pipe->update(meas, ref);
    if (pipe->update(meas, ref).mode != Mode::kEngaged)
      throw std::runtime_error("bench rig: the pipeline did not engage");
  }

  // The unavoidable rigid-body computations of a cycle, called directly in Pinocchio:
  // M (crba) and its Cholesky factorization, the Coriolis matrix (C dq for the law, C^T dq for
  // the residual), gravity, the contact Jacobian and J_c' dq.
  void floor() {
    const pinocchio::Model& pm = model.pinocchio();
    pinocchio::Data& pd = floor_data.pin;
    const Eigen::VectorXd& dq = meas.dq;
    pinocchio::crba(pm, pd, q, pinocchio::Convention::WORLD);
    pd.M.triangularView<Eigen::StrictlyLower>() = pd.M.transpose().triangularView<Eigen::StrictlyLower>();
    floor_llt.compute(pd.M);
    pinocchio::computeCoriolisMatrix(pm, pd, q, dq);
    pinocchio::computeGeneralizedGravity(pm, pd, q);
    pinocchio::forwardKinematics(pm, pd, q, dq, floor_data.zero_n);
    const pinocchio::SE3 placement(Eigen::Matrix3d::Identity(), contact.p_link);
    const auto joint = static_cast<pinocchio::JointIndex>(contact.link);
    floor_J.setZero();
    pinocchio::getFrameJacobian(pm, pd, joint, placement, pinocchio::LOCAL_WORLD_ALIGNED, floor_J);
    benchmark::DoNotOptimize(
        pinocchio::getFrameClassicalAcceleration(pm, pd, joint, placement, pinocchio::LOCAL_WORLD_ALIGNED));
    benchmark::DoNotOptimize(floor_llt.matrixLLT().data());
    benchmark::DoNotOptimize(pd.C.data());
    benchmark::DoNotOptimize(pd.g.data());
    benchmark::DoNotOptimize(floor_J.data());
  }
};

std::unique_ptr<EngagedRig> lwr4Rig(int link, ObserverVelocity velocity = ObserverVelocity::kMeasured,
                                    int extensions = 0) {
  RobotModel m = RobotModel::fromUrdf(kRoot + "/models/lwr4.urdf", Eigen::VectorXd());
  const Eigen::VectorXd q0 = (Eigen::VectorXd(7) << 0.1, -0.5, 0.1, 1.6, 0.1, -0.9, 0.2).finished();
  const ContactPoint c = link == 6 ? ContactPoint{6, Eigen::Vector3d(0.0, -0.065, 0.039)}
                                   : ContactPoint{7, Eigen::Vector3d(-0.045, 0.0, 0.025)};
  return std::make_unique<EngagedRig>(std::move(m), c, q0, Eigen::Vector3d(3.0, 14.0, 4.0).normalized() * 15.0,
                                      velocity, extensions);
}

std::unique_ptr<EngagedRig> chainRig(int n) {
  RobotModel m = RobotModel::fromUrdf(chainUrdf(n));
  Eigen::VectorXd q0(n);
  for (int i = 0; i < n; ++i) q0[i] = 0.3 * std::sin(1.7 * i + 0.4) + (i % 2 ? 0.25 : 0.0);
  return std::make_unique<EngagedRig>(std::move(m), ContactPoint{n, Eigen::Vector3d(0.03, 0.0, 0.06)}, q0,
                                      Eigen::Vector3d(3.0, 14.0, 4.0).normalized() * 15.0);
}

// The timed loop of every update() benchmark; fails the run if the rig left kEngaged.
void timeUpdate(benchmark::State& state, EngagedRig& rig) {
  const PipelineOutput* out = nullptr;
  for (auto _ : state) {
    out = &rig.pipe->update(rig.meas, rig.ref);
    benchmark::DoNotOptimize(out->tau.data());
  }
  if (out && out->mode != Mode::kEngaged) state.SkipWithError("left Mode::kEngaged during the benchmark");
}

void BM_Update(benchmark::State& state) {
  const auto velocity = state.range(1) ? ObserverVelocity::kCentralDifference : ObserverVelocity::kMeasured;
  auto rig = lwr4Rig(static_cast<int>(state.range(0)), velocity);
  timeUpdate(state, *rig);
}
BENCHMARK(BM_Update)->Args({6, 0})->Args({7, 0})->Args({7, 1})->Unit(benchmark::kMicrosecond);

void BM_UpdateExtensions(benchmark::State& state) {
  auto rig = lwr4Rig(7, ObserverVelocity::kCentralDifference, static_cast<int>(state.range(0)));
  if ((state.range(0) & 1) && !rig->pipe->gravityFit().fitted) {
    state.SkipWithError("bench rig: the gravity fit did not run at the tare");
    return;
  }
  timeUpdate(state, *rig);
}
BENCHMARK(BM_UpdateExtensions)->Arg(0)->Arg(1)->Arg(2)->Arg(3)->Unit(benchmark::kMicrosecond);

void BM_Floor(benchmark::State& state) {
  auto rig = lwr4Rig(static_cast<int>(state.range(0)));
  for (auto _ : state) rig->floor();
}
BENCHMARK(BM_Floor)->Arg(6)->Arg(7)->Unit(benchmark::kMicrosecond);

// The floor's gravity pass alone. update() skips it when the robot reports and compensates
// gravity (the default and the LWR4's case); the floor keeps it, as the issue defines it.
void BM_FloorGravityPass(benchmark::State& state) {
  auto rig = lwr4Rig(7);
  for (auto _ : state)
    benchmark::DoNotOptimize(
        pinocchio::computeGeneralizedGravity(rig->model.pinocchio(), rig->floor_data.pin, rig->q).data());
}
BENCHMARK(BM_FloorGravityPass)->Unit(benchmark::kMicrosecond);

// The central-difference residual's Coriolis term at sample k-1, the one Pinocchio pass it adds
// to a cycle: v = 0 the Coriolis matrix (computeCoriolis, C^T dq directly; before 2026-12-20),
// v = 1 C dq alone by RNEA (computeCoriolisProduct; the observer takes C^T dq from M' = C + C^T).
void BM_CentralCoriolis(benchmark::State& state) {
  const RobotModel model = RobotModel::fromUrdf(kRoot + "/models/lwr4.urdf");
  RobotData data(model);
  const Eigen::VectorXd q = (Eigen::VectorXd(7) << 0.2, 0.6, -0.3, -1.2, 0.4, 0.8, 0.1).finished();
  const Eigen::VectorXd dq = (Eigen::VectorXd(7) << 0.5, -0.4, 0.3, 0.6, -0.7, 0.9, 1.1).finished();
  Eigen::VectorXd cdq = Eigen::VectorXd::Zero(7);
  for (auto _ : state) {
    if (state.range(0) == 0) {
      computeCoriolis(model, data, q, dq);
      benchmark::DoNotOptimize(data.CTdq.data());
    } else {
      computeCoriolisProduct(model, data, q, dq, cdq);
      benchmark::DoNotOptimize(cdq.data());
    }
  }
}
BENCHMARK(BM_CentralCoriolis)->Arg(0)->Arg(1)->Unit(benchmark::kMicrosecond);

// One period of experiment 2's plant alone: MuJoCo's semi-implicit Euler step with the joint
// friction (its constraint solver) and the robot's readings (encoders, torque sensors, the
// robot's own gravity model). The arm holds q0 on a PD command (the plant adds gravity); no hand.
// With BM_Update/7/1 this is the floor of a simulated millisecond (docs/performance.md).
void BM_PlantStep(benchmark::State& state) {
  const sim::Scenario s = sim::loadScenario(kRoot + "/experiments/exp2_link7_circle.yaml", {}, kRoot);
  sim::MujocoPlant plant(s.urdf, *s.model, s.plant, s.dt);
  plant.reset(s.q0);
  Eigen::VectorXd tau = Eigen::VectorXd::Zero(s.model->n());
  for (auto _ : state) {
    const auto& r = plant.readings();
    tau = 200.0 * (s.q0 - r.q) - 20.0 * r.dq;
    plant.step(tau);
    benchmark::DoNotOptimize(plant.readings().q.data());
  }
  if (!(plant.readings().q - s.q0).allFinite() || (plant.readings().q - s.q0).norm() > 0.1)
    state.SkipWithError("the plant left q0");
}
BENCHMARK(BM_PlantStep)->Unit(benchmark::kMicrosecond);

// Times 10^5 update() calls and 10^5 floor calls, each on its own and interleaved (update,
// floor, update, ...), so both see the same machine state; a slow phase of the shared VM hits
// both. Reports the distribution of update() and the ratio of the medians. The medians are
// robust to preemption, which inflates the means.
void BM_Latency(benchmark::State& state) {
  auto rig = lwr4Rig(static_cast<int>(state.range(0)));
  std::vector<double> up, fl;
  up.reserve(static_cast<size_t>(state.max_iterations));
  fl.reserve(static_cast<size_t>(state.max_iterations));
  const PipelineOutput* out = nullptr;
  for (auto _ : state) {
    const auto t0 = std::chrono::steady_clock::now();
    out = &rig->pipe->update(rig->meas, rig->ref);
    benchmark::DoNotOptimize(out->tau.data());
    const auto t1 = std::chrono::steady_clock::now();
    rig->floor();
    const auto t2 = std::chrono::steady_clock::now();
    state.SetIterationTime(std::chrono::duration<double>(t1 - t0).count());
    up.push_back(std::chrono::duration<double, std::micro>(t1 - t0).count());
    fl.push_back(std::chrono::duration<double, std::micro>(t2 - t1).count());
  }
  if (out && out->mode != Mode::kEngaged) state.SkipWithError("left Mode::kEngaged during the benchmark");
  std::sort(up.begin(), up.end());
  std::sort(fl.begin(), fl.end());
  auto pct = [](const std::vector<double>& v, double p) {
    return v[std::min(v.size() - 1, static_cast<size_t>(p * static_cast<double>(v.size())))];
  };
  state.counters["median_us"] = pct(up, 0.5);
  state.counters["floor_median_us"] = pct(fl, 0.5);
  state.counters["ratio"] = pct(up, 0.5) / pct(fl, 0.5);
  state.counters["p99_us"] = pct(up, 0.99);
  state.counters["p999_us"] = pct(up, 0.999);
  state.counters["max_us"] = up.back();
  state.counters["p999_over_median"] = pct(up, 0.999) / pct(up, 0.5);
}
BENCHMARK(BM_Latency)->Arg(6)->Arg(7)->Iterations(100000)->UseManualTime()->Unit(benchmark::kMicrosecond);

void BM_UpdateChain(benchmark::State& state) {
  auto rig = chainRig(static_cast<int>(state.range(0)));
  timeUpdate(state, *rig);
  state.counters["n"] = static_cast<double>(state.range(0));
}
BENCHMARK(BM_UpdateChain)->Arg(7)->Arg(14)->Arg(28)->Arg(56)->Unit(benchmark::kMicrosecond);

void BM_FloorChain(benchmark::State& state) {
  auto rig = chainRig(static_cast<int>(state.range(0)));
  for (auto _ : state) rig->floor();
  state.counters["n"] = static_cast<double>(state.range(0));
}
BENCHMARK(BM_FloorChain)->Arg(7)->Arg(14)->Arg(28)->Arg(56)->Unit(benchmark::kMicrosecond);

// Whole-scenario throughput: the loop with the in-memory log (every cycle), then the log file.
// Arg 0: loop and log only; 1: also writes log.npy; 2: also writes log.csv; 3: what `hfvc run`
// does: log.npy streamed row by row, no in-memory log (so no first touch of its pages).
// Five runs, median reported.
void BM_SimulateExperiment2(benchmark::State& state) {
  const sim::Scenario s = sim::loadScenario(kRoot + "/experiments/exp2_link7_circle.yaml", {}, kRoot);
  const long file = state.range(0);
  double wall = 0.0;
  for (auto _ : state) {
    const auto t0 = std::chrono::steady_clock::now();
    sim::RunOptions opt;
    std::optional<sim::NpyLogWriter> stream;
    if (file == 3) {
      stream.emplace("/tmp/hfvc_bench_exp2_stream.npy");
      opt.keep_log = false;
      opt.sinks.push_back(&*stream);
    }
    const sim::RunResult r = sim::runExperiment(s, opt);
    if (file == 1) r.log.writeNpy("/tmp/hfvc_bench_exp2.npy");
    if (file == 2) r.log.writeCsv("/tmp/hfvc_bench_exp2.csv");
    wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    state.SetIterationTime(wall);
  }
  state.counters["simulated_s"] = s.duration;
  state.counters["real_time_factor"] = s.duration / wall;
}
BENCHMARK(BM_SimulateExperiment2)
    ->Arg(0)
    ->Arg(1)
    ->Arg(2)
    ->Arg(3)
    ->Iterations(1)
    ->Repetitions(5)
    ->ReportAggregatesOnly(true)
    ->UseManualTime()
    ->Unit(benchmark::kMillisecond);

// One ProprioceptiveLocalizer::update() (the default parameters: links 5-7 of the LWR4) with
// the exact residual of a push on link <k>, over 64 random poses and contacts (cycled); the
// kinematics are computed outside the timed call, as the Pipeline has them already. lower: 1 the
// default (link 4 searched as an alternative when it could matter: a push on link 4 makes it run
// in most updates), 0 lower_alternatives false. prior: 1, fused (localization.fused_gate 5 cm)
// with a camera-like fix, the true point moved 15 mm in a random direction. Counters: evaluations
// is the last update's, max_evaluations the most any timed update made.
void BM_ProprioceptiveLocalize(benchmark::State& state) {
  static const RobotModel model = RobotModel::fromUrdf(kRoot + "/models/lwr4.urdf");
  const int k = static_cast<int>(state.range(0));
  const bool tracking = state.range(1) != 0;
  ProprioceptiveLocalizerParams params;
  params.tracking = tracking;
  params.seed_reach = 1e-3 * static_cast<double>(state.range(2));
  params.lower_alternatives = state.range(3) != 0;
  ProprioceptiveLocalizer loc(model, params);
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-0.85, 0.85);
  std::vector<std::unique_ptr<RobotData>> datas;
  std::vector<Eigen::VectorXd> rs;
  std::vector<ContactPoint> priors;
  const bool with_prior = state.range(4) != 0;
  std::normal_distribution<double> unit(0.0, 1.0);
  while (datas.size() < 64) {
    auto d = std::make_unique<RobotData>(model);
    Eigen::VectorXd q(7);
    for (int i = 0; i < 7; ++i) q[i] = u(rng) * model.positionUpper()[i];
    computeDynamics(model, *d, q, Eigen::VectorXd::Zero(7));
    sim::ContactSample c;
    if (k == 0) {  // nobody touches: r = 0, the grid alone
      rs.push_back(Eigen::VectorXd::Zero(7));
      priors.push_back(ContactPoint{7, Eigen::Vector3d::Zero()});
      datas.push_back(std::move(d));
      continue;
    }
    if (!sim::sampleContact(model, *d, k, {}, rng, c)) continue;
    computeContactKinematics(model, *d, c.contact);
    rs.push_back(d->J_c.transpose() * c.force);
    const Eigen::Vector3d moved = c.point + 0.015 * Eigen::Vector3d(unit(rng), unit(rng), unit(rng)).normalized();
    priors.push_back(ContactPoint{k, d->pin.oMi[static_cast<size_t>(k)].actInv(moved)});
    datas.push_back(std::move(d));
  }
  auto update = [&](size_t j, ProprioceptiveLocalizerState& st) -> const ProprioceptiveFix& {
    return loc.update(*datas[j], rs[j], st, with_prior ? &priors[j] : nullptr, 0.05);
  };
  // without tracking one state for all pushes (as before); with it, one per push, warmed up
  std::vector<ProprioceptiveLocalizerState> sts(tracking ? datas.size() : 1);
  size_t tracked = 0;
  if (tracking)
    for (size_t j = 0; j < datas.size(); ++j) {
      for (int t = 0; t < 10; ++t) update(j, sts[j]);
      tracked += sts[j].tracking;
    }
  size_t i = 0, valid = 0, total = 0;
  int max_evaluations = 0;
  for (auto _ : state) {
    const ProprioceptiveFix& f = update(i, sts[tracking ? i : 0]);
    benchmark::DoNotOptimize(f.point.data());
    valid += f.status != LocalizationStatus::kNoForce;
    max_evaluations = std::max(max_evaluations, f.evaluated);
    ++total;
    i = (i + 1) % datas.size();
  }
  state.counters["tracked"] = static_cast<double>(tracked) / static_cast<double>(datas.size());
  state.counters["candidates"] = loc.candidates();
  state.counters["evaluations"] = loc.fix().evaluated;
  state.counters["max_evaluations"] = max_evaluations;
  state.counters["with_fit"] = static_cast<double>(valid) / std::max<size_t>(total, 1);
}
BENCHMARK(BM_ProprioceptiveLocalize)
    ->ArgsProduct({{0, 4, 5, 6, 7}, {0, 1}, {0, 40}, {1, 0}, {0}})
    ->ArgNames({"link", "tracking", "reach_mm", "lower", "prior"})
    ->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_ProprioceptiveLocalize)  // fused: the defaults with the camera's fix as the prior
    ->ArgsProduct({{5, 6, 7}, {0}, {0}, {1}, {1}})
    ->ArgNames({"link", "tracking", "reach_mm", "lower", "prior"})
    ->Unit(benchmark::kMicrosecond);

// The localizer's tail: 1024 pushes on random links 4-7 (sim::sampleContact, random poses), r
// with 0.02 N m of noise per joint, so that refusals, fallbacks and the link-4 search all occur;
// prior 1: fused, the true point moved 15 mm as the camera's fix. Each update is timed on its
// own (steady_clock around the call). A state per push, warmed up by 5 updates, so that the
// confirmation and the track are those of a held push. max_us includes whatever the OS did in
// that call; us_at_max_evaluations is the time of the update with the most evaluations.
void BM_ProprioceptiveLatency(benchmark::State& state) {
  static const RobotModel model = RobotModel::fromUrdf(kRoot + "/models/lwr4.urdf");
  const bool with_prior = state.range(0) != 0;
  ProprioceptiveLocalizer loc(model, {});
  std::mt19937 rng(9);
  std::uniform_real_distribution<double> u(-0.85, 0.85);
  std::uniform_int_distribution<int> link(4, 7);
  std::normal_distribution<double> noise(0.0, 0.02), unit(0.0, 1.0);
  std::vector<std::unique_ptr<RobotData>> datas;
  std::vector<Eigen::VectorXd> rs;
  std::vector<ContactPoint> priors;
  while (datas.size() < 1024) {
    auto d = std::make_unique<RobotData>(model);
    Eigen::VectorXd q(7);
    for (int i = 0; i < 7; ++i) q[i] = u(rng) * model.positionUpper()[i];
    computeDynamics(model, *d, q, Eigen::VectorXd::Zero(7));
    sim::ContactSample c;
    const int k = link(rng);
    if (!sim::sampleContact(model, *d, k, {}, rng, c)) continue;
    computeContactKinematics(model, *d, c.contact);
    Eigen::VectorXd r = d->J_c.transpose() * c.force;
    for (int j = 0; j < 7; ++j) r[j] += noise(rng);
    rs.push_back(r);
    const Eigen::Vector3d moved = c.point + 0.015 * Eigen::Vector3d(unit(rng), unit(rng), unit(rng)).normalized();
    priors.push_back(ContactPoint{k, d->pin.oMi[static_cast<size_t>(k)].actInv(moved)});
    datas.push_back(std::move(d));
  }
  std::vector<ProprioceptiveLocalizerState> sts(datas.size());
  auto update = [&](size_t j) -> const ProprioceptiveFix& {
    return loc.update(*datas[j], rs[j], sts[j], with_prior ? &priors[j] : nullptr, 0.05);
  };
  for (size_t j = 0; j < datas.size(); ++j)
    for (int t = 0; t < 5; ++t) update(j);
  std::vector<double> us;
  us.reserve(static_cast<size_t>(state.max_iterations));
  int max_evaluations = 0;
  double us_at_max = 0.0;
  size_t i = 0;
  for (auto _ : state) {
    const auto t0 = std::chrono::steady_clock::now();
    const ProprioceptiveFix& f = update(i);
    benchmark::DoNotOptimize(f.point.data());
    const auto t1 = std::chrono::steady_clock::now();
    state.SetIterationTime(std::chrono::duration<double>(t1 - t0).count());
    const double dt_us = std::chrono::duration<double, std::micro>(t1 - t0).count();
    us.push_back(dt_us);
    if (f.evaluated > max_evaluations) {
      max_evaluations = f.evaluated;
      us_at_max = dt_us;
    }
    i = (i + 1) % datas.size();
  }
  std::sort(us.begin(), us.end());
  auto pct = [&](double p) { return us[std::min(us.size() - 1, static_cast<size_t>(p * static_cast<double>(us.size())))]; };
  state.counters["median_us"] = pct(0.5);
  state.counters["p99_us"] = pct(0.99);
  state.counters["p999_us"] = pct(0.999);
  state.counters["max_us"] = us.back();
  state.counters["max_evaluations"] = max_evaluations;
  state.counters["us_at_max_evaluations"] = us_at_max;
}
BENCHMARK(BM_ProprioceptiveLatency)->Arg(0)->Arg(1)->ArgName("prior")->Iterations(100000)->UseManualTime()->Unit(benchmark::kMicrosecond);

}  // namespace

BENCHMARK_MAIN();
