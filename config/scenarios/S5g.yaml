# Scenario file; format: config/scenarios/README.md. Times in s from the start of magnetisation.
scenario:
  name: S5g
  description: "Current-sensor noise: Gaussian, sigma = 0.05 A per phase, seed 1; 0 -> 30 rpm ramp over 0.3-0.8 s; rated load (7.2 N*m) step at 1.5 s; end 3.5 s (goal G2)"
  t_end: 3.5
  units: {speed: rpm, torque: N*m}
  speed_reference:
    - [0.0, 0.0]
    - [0.3, 0.0]
    - [0.8, 30.0]
  load_torque:
    - [0.0, 0.0]
    - [1.5, 0.0]
    - [1.5, 7.2]
  plant_events: []
  sensor: {noise_std: 0.05, offset: [0.0, 0.0, 0.0], quantum: 0.0, seed: 1}
  windows:
    - {name: noload_30rpm, t0: 1.0, t1: 1.5}
    - {name: loaded_30rpm, t0: 2.0, t1: 3.5}
  load_steps: [1.5]
