// hfvc_localization_study — the camera-free localizer's accuracy in the MuJoCo plant
// (docs/method.md#proprioceptive-accuracy; driven by scripts/localization_study.py).
//
//   hfvc_localization_study SCENARIO.yaml OUT.csv --link K --contacts N [--seed S]
//                           [--torque link_side|motor_side|motor_side_model] [--min-link M]
//                           [--set key=value ...]   (scenario overrides, as hfvc run's)
//
// Per contact: a random posture (each joint at least 0.3 rad from its limits), a random
// touchable point of link K's collision surface and a random push (5-30 N, within 30 deg of
// the inward normal; sim::sampleContact); the plant of SCENARIO (its noise, friction and mass
// error), the arm held by the Pipeline (never engaged) with localization.source proprioceptive.
// The push ramps from 0 at t = 0.3 s to full at 0.4 s and holds until 0.7 s. One CSV row per
// contact: the fix at the end, the time from |F| >= 5 N to the first fix on the right link within
// 2 cm, the Pipeline's update time, and the localizer's status, fit, best alternative's fit and
// |r|, 50 ms after |F| reached 5 N and at the end. Torque cases: link_side (the plant's link-side torque
// sensors, as the LWR4's and the FR3's: the signal is after the joints' friction, so the residual
// has no friction model); motor_side (the commanded torque: joint friction is in the residual, no
// model); motor_side_model (the same, with the plant's friction as the residual's friction model).
// The case sets controller.observer.friction's coulomb and viscous terms, each unless a --set
// gives it: a scenario written for franky-sim (experiments/fr3_*.yaml, whose tau_J is before the
// friction) carries a friction model that, on the link-side signal, would count the friction twice.
#include "hfvc/plant/mujoco_plant.hpp"
#include "hfvc/sim/contact_sampler.hpp"
#include "hfvc/sim/scenario.hpp"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <iostream>
#include <random>
#include <string>

using namespace hfvc;

namespace {

int usage() {
  std::cerr << "usage: hfvc_localization_study SCENARIO.yaml OUT.csv [--link K (7)] [--contacts N (100)] [--seed S (1)]\n"
               "       [--torque link_side|motor_side|motor_side_model] [--min-link M] [--set key=value ...]\n"
               "OUT.csv must not exist.\n";
  return 2;
}

// an integer flag's value, or an error that names the flag and the value given
long parseInteger(const std::string& flag, const std::string& v, long lo, long hi) {
  std::size_t end = 0;
  long x = 0;
  try {
    x = std::stol(v, &end);
  } catch (const std::exception&) {
    end = 0;
  }
  if (end == 0 || end != v.size() || x < lo || x > hi)
    throw std::invalid_argument(flag + ": must be an integer in [" + std::to_string(lo) + ", " + std::to_string(hi) +
                                "] (got '" + v + "')");
  return x;
}

constexpr double kRampStart = 0.3, kRampTime = 0.1, kEnd = 0.7, kConvergedWithin = 0.02, kConvergedBy = 0.05;

}  // namespace

int main(int argc, char** argv) {
  if (argc < 3) return usage();
  const std::string scenario = argv[1], out_csv = argv[2];
  int link = 7, contacts = 100, min_link = 0;
  unsigned seed = 1;
  std::string torque = "link_side";
  std::vector<std::pair<std::string, std::string>> extra;
  try {
    if ((argc - 3) % 2 != 0) throw std::invalid_argument(std::string(argv[argc - 1]) + ": a flag needs a value");
    for (int i = 3; i + 1 < argc; i += 2) {
      const std::string k = argv[i], v = argv[i + 1];
      if (k == "--set" && v.find('=') != std::string::npos) extra.push_back({v.substr(0, v.find('=')), v.substr(v.find('=') + 1)});
      else if (k == "--link") link = static_cast<int>(parseInteger(k, v, 1, 1000));
      else if (k == "--contacts") contacts = static_cast<int>(parseInteger(k, v, 1, 100000000));
      else if (k == "--seed") seed = static_cast<unsigned>(parseInteger(k, v, 0, 4294967295L));
      else if (k == "--torque") torque = v;
      else if (k == "--min-link") min_link = static_cast<int>(parseInteger(k, v, 0, 1000));  // 0: the scenario's
      else return usage();
    }
    if (torque != "link_side" && torque != "motor_side" && torque != "motor_side_model")
      throw std::invalid_argument("--torque: must be link_side | motor_side | motor_side_model (got '" + torque + "')");
    std::vector<std::pair<std::string, std::string>> sets = {{"localization.source", "proprioceptive"},
                                                             {"controller.supervisor.engage_force", "500"},
                                                             {"controller.supervisor.max_force", "1000"}};
    if (min_link > 0) sets.push_back({"localization.proprioceptive.min_link", std::to_string(min_link)});
    if (torque != "link_side") sets.push_back({"controller.observer.torque", "commanded"});
    sets.insert(sets.end(), extra.begin(), extra.end());
    sim::Scenario s = sim::loadScenario(scenario, sets, HFVC_SOURCE_DIR);
    const RobotModel& model = *s.model;
    if (link < 1 || link > model.n())
      throw std::invalid_argument("--link: must be in [1, " + std::to_string(model.n()) + "] (got " + std::to_string(link) + ")");
    // the residual's friction model: the case's, for each of the two terms a --set does not give
    auto given = [&extra](const char* key) {
      for (const auto& kv : extra)
        if (kv.first == key) return true;
      return false;
    };
    auto& fm = s.controller.observer.friction;
    const bool plant_model = torque == "motor_side_model";
    if (!given("controller.observer.friction.coulomb")) {
      if (plant_model) fm.coulomb = s.plant.coulomb;
      else fm.coulomb.setZero();
    }
    if (!given("controller.observer.friction.viscous")) {
      if (plant_model) fm.viscous = s.plant.viscous;
      else fm.viscous.setZero();
    }
    sim::MujocoPlant plant(s.urdf, model, s.plant, s.dt);
    Pipeline pipe(model, s.controller, s.dt);
    RobotData data(model);
    Measurements meas;
    meas.resize(model.n());
    ControlReference ref;
    ref.F_d = s.reference.F_d;
    FILE* f = std::fopen(out_csv.c_str(), "wx");  // never overwrites a file (it may be the user's)
    if (!f)
      throw std::runtime_error("OUT.csv: cannot create '" + out_csv + "'" +
                               (std::filesystem::exists(out_csv) ? ": the file exists (choose a new name)" : ""));
    std::fprintf(f, "link,index,force,angle,status,est_link,error,converge_time,valid_share,update_us_mean,update_us_max,"
                    "status_50ms,fit_50ms,alternative_fit_50ms,residual_norm_50ms,fit,alternative_fit,residual_norm\n");
    const int steps = static_cast<int>(std::lround(kEnd / s.dt));
    constexpr int kMaxDraws = 1000;  // postures tried per contact before giving up
    int draw = 0;                    // postures tried for this contact
    for (int i = 0; i < contacts; ++i) {
      // the first draw of contact i is the one it always had; a failed draw tries another posture
      std::mt19937 rng(seed * 1000003u + static_cast<unsigned>(link) * 7919u + static_cast<unsigned>(i) +
                       static_cast<unsigned>(draw) * 2654435761u);
      Eigen::VectorXd q(model.n());
      std::uniform_real_distribution<double> u(0.0, 1.0);
      for (int j = 0; j < model.n(); ++j) {
        const double lo = model.positionLower()[j] + 0.3, hi = model.positionUpper()[j] - 0.3;
        q[j] = lo + (hi - lo) * u(rng);
      }
      computeDynamics(model, data, q, Eigen::VectorXd::Zero(model.n()));
      sim::ContactSample c;
      if (!sim::sampleContact(model, data, link, {}, rng, c)) {
        if (++draw >= kMaxDraws)
          throw std::runtime_error("--link " + std::to_string(link) + ": no touchable point found in " +
                                   std::to_string(kMaxDraws) + " random postures (contact " + std::to_string(i) + ")");
        --i;
        continue;
      }
      draw = 0;
      const Eigen::Vector3d F = c.force;
      plant.reset(q);
      plant.setContact(c.contact, [F](double t, const Eigen::Vector3d&, const Eigen::Vector3d&) {
        return std::clamp((t - kRampStart) / kRampTime, 0.0, 1.0) * F;
      });
      pipe.reset();
      double t5 = NAN, t_conv = NAN, us_sum = 0, us_max = 0;
      ProprioceptiveFix at50;  // the localizer's answer 50 ms after |F| reached 5 N (why a fix is late)
      bool have50 = false;
      int valid_steps = 0, hold_steps = 0;
      const PipelineOutput* out = nullptr;
      for (int k = 0; k <= steps; ++k) {
        const double t = k * s.dt;
        const sim::RobotReadings& rd = plant.readings();
        meas.q = rd.q;
        meas.dq = rd.dq;
        meas.tau_msr = rd.tau_msr;
        meas.g_robot = rd.g_robot;
        const auto t0 = std::chrono::steady_clock::now();
        out = &pipe.update(meas, ref);
        const double us = 1e6 * std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        us_sum += us;
        us_max = std::max(us_max, us);
        const sim::PlantTruth& tr = plant.truth();
        // (truth's force is the last step's: before the ramp it can still be the previous contact's)
        if (std::isnan(t5) && t > kRampStart && tr.contact_force.norm() >= 5.0) t5 = t;
        const ProprioceptiveFix& fx = out->localization;
        const bool good = fx.valid() && fx.contact.link == link && (fx.point - tr.contact_point).norm() <= kConvergedWithin;
        if (!std::isnan(t5) && std::isnan(t_conv) && good) t_conv = t;
        if (!std::isnan(t5) && !have50 && t >= t5 + kConvergedBy - 1e-9) {
          at50 = fx;
          have50 = true;
        }
        if (t >= kRampStart + kRampTime) {
          ++hold_steps;
          valid_steps += fx.valid();
        }
        if (k < steps) plant.step(out->tau);
      }
      const ProprioceptiveFix& fx = out->localization;
      const double err = fx.valid() ? (fx.point - plant.truth().contact_point).norm() : NAN;
      const double angle = std::acos(std::clamp(-F.normalized().dot(c.normal), -1.0, 1.0));
      std::fprintf(f, "%d,%d,%.4f,%.4f,%s,%d,%.6g,%.6g,%.4f,%.3f,%.3f,%s,%.6g,%.6g,%.6g,%.6g,%.6g,%.6g\n", link, i, F.norm(),
                   angle, localizationStatusName(fx.status), fx.valid() ? fx.contact.link : 0, err, t_conv - t5,
                   static_cast<double>(valid_steps) / std::max(hold_steps, 1), us_sum / (steps + 1), us_max,
                   have50 ? localizationStatusName(at50.status) : "none", have50 ? at50.fit : NAN,
                   have50 ? at50.alternative_fit : NAN, have50 ? at50.residual_norm : NAN, fx.fit, fx.alternative_fit,
                   fx.residual_norm);
    }
    std::fclose(f);
  } catch (const std::exception& e) {
    std::cerr << "hfvc_localization_study: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
