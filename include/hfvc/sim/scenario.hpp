// hfvc simulation — a scenario: everything one experiment needs, loaded from YAML.
//
// Every key has a type, a unit, a default, a range and a description (scenarioSchema()); loading
// checks each of them and rejects unknown keys, so a typo is an error naming the key, not a
// silently ignored default. `hfvc params` prints the table. The controller.* and localization.*
// keys are generated from the library's own parameter descriptions (common/params.hpp), with
// the struct paths as keys; the defaults everywhere are the structs' own.
#pragma once

#include "hfvc/localization/contact_localizer.hpp"
#include "hfvc/pipeline.hpp"
#include "hfvc/plant/mujoco_plant.hpp"
#include "hfvc/sim/depth_camera.hpp"
#include "hfvc/sim/human_partner.hpp"

#include <memory>
#include <string>
#include <utility>
#include <vector>

namespace hfvc::sim {

enum class ReferenceType { kConstant, kCircle };

struct ReferenceParams {
  double F_d = 15.0;                                 ///< [N]
  ReferenceType type = ReferenceType::kConstant;
  Eigen::Vector2d nu_d = Eigen::Vector2d(0.015, 0.03);  ///< [m/s] (constant)
  double radius = 0.12;                              ///< [m] (circle, eq. (24))
  double period = 10.0;                              ///< [s] (circle)
};

/// Faults injected by the runner (the fault matrix, docs/safety.md). Defaults: none.
struct FaultParams {
  double period_jitter = 0.0;  ///< actual control period = dt (1 + U(-j, j)), [0, 0.5)
  int miss_every = 0;          ///< every k-th cycle the controller is not run and the robot
                               ///< keeps the previous torque, [0, 1e6] (0: never)
  double nan_dq_at = -1.0;     ///< [s] dq_1 is NaN for the cycle at this time (< 0: never)
  unsigned seed = 4;           ///< jitter seed
};

/// The Franka bridge's settings (`hfvc-franka`, python/hfvc/franka.py; README "Run on a Franka
/// FR3"). Unused by `hfvc run`.
struct FrankaParams {
  /// The fixed handle the person touches: the contact point the bridge gives the pipeline (no
  /// camera). On the robot, mark it; in the simulator the hand touches at human.link/point.
  /// handle.link 0 (the default): human.link and human.point.
  ContactPoint handle{0, Eigen::Vector3d(0.0, 0.0, 0.0)};
  double collision_torque = 80.0;  ///< [N m] libfranka's joint collision thresholds, all joints
  double collision_force = 100.0;  ///< [N] libfranka's Cartesian collision thresholds
  double max_cycle_time = 8e-4;    ///< [s] readOnce -> writeOnce budget
  int max_overruns = 5;            ///< consecutive overruns that stop the bridge
  double settle_time = 0.5;        ///< [s] after the scenario's duration: hold, then finish
};

/// A second hand on the robot at the same time as the first (a fault: the localization, camera
/// or proprioceptive, assumes one contact). It is a copy of `human` (stiffness, damping,
/// wander, tremor, release) with its own point, direction, force and arrival, and no extra push.
/// The camera sees the first hand only. link 0 (the default): no second hand.
struct SecondHand {
  ContactPoint touch{0, Eigen::Vector3d::Zero()};  ///< where it touches (link 0: nowhere)
  Eigen::Vector3d direction = Eigen::Vector3d::UnitY();  ///< its push direction (world)
  double push_force = 10.0;                            ///< [N] what it presses with
  double t_approach = 0.3;                             ///< [s] it starts approaching
  /// The second hand's HumanParams, derived from the first's.
  HumanParams params(const HumanParams& first) const;
};

struct Scenario {
  std::string name = "scenario";
  std::string urdf;           ///< absolute path, resolved at load
  /// The robot's model, parsed once at load from `urdf`, with `armature` (shared by copies).
  std::shared_ptr<const RobotModel> model;
  Eigen::VectorXd armature;   ///< [kg m^2] reflected rotor inertia per joint
  double duration = 12.0;     ///< [s]
  double dt = 1e-3;           ///< [s] control period (Pipeline, plant, localizer)
  Eigen::VectorXd q0;         ///< [rad]
  ContactPoint touch{6, Eigen::Vector3d(0.0, -0.065, 0.04)};  ///< where the hand touches (ground truth)
  /// The hand slides on the link: the touch point moves by `slide` (link frame [m]) at constant
  /// speed from slide_start over slide_time [s] (a fault: the contact is not fixed on the link).
  Eigen::Vector3d slide = Eigen::Vector3d::Zero();
  double slide_start = 0.0, slide_time = 1.0;
  PipelineParams controller;
  ReferenceParams reference;
  PlantParams plant;
  HumanParams human;
  SecondHand human2;
  CameraParams camera;
  LocalizerParams localization;
  FaultParams faults;
  FrankaParams franka;
  int log_decimation = 1;
};

/// One row of the schema.
struct ParamSpec {
  std::string key;      ///< dotted path, e.g. "controller.control.k_f"
  std::string type;     ///< "number", "integer", "bool", "string", "vector[N]", "vector[n]" (n joints), "list of links"
  std::string unit;
  std::string default_value;  ///< as YAML
  std::string range;          ///< human-readable allowed range
  std::string description;
};

/// The whole schema (for docs and `hfvc params`).
const std::vector<ParamSpec>& scenarioSchema();

/// Loads and validates a scenario. `overrides` are (dotted key, YAML value) pairs applied on top
/// of the file (the CLI's --set). Relative paths are resolved against `repo_root`.
/// Throws ConfigError whose message starts with the offending key.
Scenario loadScenario(const std::string& yaml_path, const std::vector<std::pair<std::string, std::string>>& overrides,
                      const std::string& repo_root);

}  // namespace hfvc::sim
