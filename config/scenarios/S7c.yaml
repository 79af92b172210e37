# Scenario file; format: config/scenarios/README.md. Times in s from the start of magnetisation.
# Carrier PWM (docs/design.md §1.3): S3 behind a switching inverter, symmetric triangular
# carrier of period T_s (single update, currents sampled at its peak), a 2 us dead time by
# the sign of the plant's own phase currents; the controller's dead-time compensation on
# (params overlay dead_time_2us_comp.yaml).
scenario:
  name: S7c
  description: "Carrier PWM: S3 (0 -> 30 rpm over 0.3-0.4 s, rated load from 1.5 s, end 3.0 s) behind a switching inverter (single update, t_d = 2 us), dead-time compensation on"
  t_end: 3.0
  units: {speed: rpm, torque: N*m}
  speed_reference:
    - [0.0, 0.0]
    - [0.3, 0.0]
    - [0.4, 30.0]
  load_torque:
    - [0.0, 0.0]
    - [1.5, 0.0]
    - [1.5, 7.2]
  plant_events: []
  sensor: {noise_std: 0.0, offset: [0.0, 0.0, 0.0], quantum: 0.0, seed: 1}
  plant:
    pwm: single
  params: [dead_time_2us_comp.yaml]
  windows:
    - {name: noload_30rpm, t0: 0.8, t1: 1.5}
    - {name: loaded_30rpm, t0: 2.0, t1: 3.0}
  load_steps: [1.5]
