# Scenario file; format: config/scenarios/README.md. Times in s from the start of magnetisation.
scenario:
  name: S1
  description: "Rated speed: 0 -> 1440 rpm ramp over 0.3-0.8 s; rated load (7.2 N*m) step at 1.5 s, removed at 2.5 s; end 3.0 s"
  t_end: 3.0
  units: {speed: rpm, torque: N*m}
  speed_reference:
    - [0.0, 0.0]
    - [0.3, 0.0]
    - [0.8, 1440.0]
  load_torque:
    - [0.0, 0.0]
    - [1.5, 0.0]
    - [1.5, 7.2]
    - [2.5, 7.2]
    - [2.5, 0.0]
  plant_events: []
  sensor: {noise_std: 0.0, offset: [0.0, 0.0, 0.0], quantum: 0.0, seed: 1}
  windows:
    - {name: noload_1440rpm, t0: 1.2, t1: 1.5}
    - {name: loaded_1440rpm, t0: 2.1, t1: 2.5}
  load_steps: [1.5]
