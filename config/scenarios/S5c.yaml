# Scenario file; format: config/scenarios/README.md. Times in s from the start of magnetisation.
# Plant R_r = 1.5 x nominal from t = 0 (the controller and estimators keep the nominal R_r).
# Window loaded_bias: detuning bias (G6, no Rr adaptation); loaded_adapted: >= 5 s after the load (G6, with adaptation).
scenario:
  name: S5c
  description: "Rotor-resistance detuning: plant R_r x 1.5 from t = 0; 0 -> 30 rpm ramp over 0.8-1.3 s; rated load (7.2 N*m) step at 1.6 s; end 7.0 s (goal G6)"
  t_end: 7.0
  units: {speed: rpm, torque: N*m}
  speed_reference:
    - [0.0, 0.0]
    - [0.8, 0.0]
    - [1.3, 30.0]
  load_torque:
    - [0.0, 0.0]
    - [1.6, 0.0]
    - [1.6, 7.2]
  plant_events:
    - {t: 0.0, param: R_r, scale: 1.5, ramp: 0.0}
  sensor: {noise_std: 0.0, offset: [0.0, 0.0, 0.0], quantum: 0.0, seed: 1}
  windows:
    - {name: noload_30rpm, t0: 1.4, t1: 1.6}
    - {name: loaded_bias, t0: 2.1, t1: 3.0}
    - {name: loaded_adapted, t0: 6.6, t1: 7.0}
  load_steps: [1.6]
