# Acceptance bounds of the paper's two experiments (the simulation issue), read by
# scripts/summarize.py (the main job's table) and by tests/test_experiments.cpp (CI).
# Each metric is measured from engagement + 1 s until the extra push (src/sim/experiment.cpp).
# Ideal variants (scenario name ending in _ideal): the metrics listed in `tighten` are
# held to bound / 10.
bounds:
  rms_force_error:         {op: "<=", value: 1.5,   unit: N}
  rms_estimate_error:      {op: "<=", value: 1.5,   unit: N}
  rms_velocity_error:      {op: "<=", value: 0.003, unit: m/s}
  path_slope_error:        {op: "<=", value: 0.1,   unit: ""}
  circle_radius_error:     {op: "<=", value: 0.005, unit: m}
  circle_laps:             {op: ">=", value: 3.5,   unit: ""}
  engage_delay:            {op: "<=", value: 0.020, unit: s}
  rest_time_after_release: {op: "<=", value: 0.5,   unit: s}
  max_torque_ratio:        {op: "<=", value: 1.0,   unit: ""}
  min_joint_margin:        {op: ">=", value: 0.0,   unit: rad}
  disengaged_in_window:    {op: "<=", value: 0.0,   unit: ""}
tighten: [rms_force_error, rms_estimate_error, rms_velocity_error, path_slope_error, circle_radius_error]
