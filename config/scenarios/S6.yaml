# Scenario file; format: config/scenarios/README.md. Times in s from the start of magnetisation.
# Documented, not pass/fail: regenerating at f_e about 0 is unobservable for a fundamental-model
# estimator. The load is ramped, so it has no load step (load_steps: []).
scenario:
  name: S6
  description: "Low-speed regeneration: 0 -> 60 rpm ramp over 0.3-0.5 s; load ramped 0 -> -7.2 N*m over 1.0-1.1 s (the load drives the shaft, f_e about 0); end 3.0 s"
  t_end: 3.0
  units: {speed: rpm, torque: N*m}
  speed_reference:
    - [0.0, 0.0]
    - [0.3, 0.0]
    - [0.5, 60.0]
  load_torque:
    - [0.0, 0.0]
    - [1.0, 0.0]
    - [1.1, -7.2]
  plant_events: []
  sensor: {noise_std: 0.0, offset: [0.0, 0.0, 0.0], quantum: 0.0, seed: 1}
  windows:
    - {name: noload_60rpm, t0: 0.6, t1: 1.0}
    - {name: regen_60rpm, t0: 1.6, t1: 3.0}
  load_steps: []
