# Scenario file; format: config/scenarios/README.md. Times in s from the start of magnetisation.
# S1 in per unit of motor.n_rated / motor.T_rated, so it runs on any motor.
scenario:
  name: S1pu
  description: "S1 in per unit: 0 -> 1.0 pu speed ramp over 0.3-0.8 s; 1.0 pu load step at 1.5 s, removed at 2.5 s; end 3.0 s"
  t_end: 3.0
  units: {speed: pu, torque: pu}
  speed_reference:
    - [0.0, 0.0]
    - [0.3, 0.0]
    - [0.8, 1.0]
  load_torque:
    - [0.0, 0.0]
    - [1.5, 0.0]
    - [1.5, 1.0]
    - [2.5, 1.0]
    - [2.5, 0.0]
  plant_events: []
  sensor: {noise_std: 0.0, offset: [0.0, 0.0, 0.0], quantum: 0.0, seed: 1}
  windows:
    - {name: noload_rated_speed, t0: 1.2, t1: 1.5}
    - {name: loaded_rated_speed, t0: 2.1, t1: 2.5}
  load_steps: [1.5]
