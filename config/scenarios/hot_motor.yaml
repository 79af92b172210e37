# Scenario file; format: config/scenarios/README.md. Times in s from the start of magnetisation.
# Issue 20's hot motor: the plant's R_s x 1.15 and R_r x 1.3 from t = 0 (a motor about
# +40 K / +75 K above its nameplate temperature), held constant (no thermal model: the
# worst case of S9 frozen); the controller and every observer keep the nameplate.
# Windows: rated motoring 3.0-4.0 s, rated regenerating 5.5-6.5 s (judged: |mean| <= 3 rpm,
# RMS <= 5 rpm in both).
scenario:
  name: hot_motor
  description: "Hot motor: plant R_s x 1.15, R_r x 1.3 from t = 0; 0 -> 150 rpm ramp over 0.3-0.8 s; rated load (7.2 N*m) at 1.5 s, -rated (regenerating) at 4.0 s; end 6.5 s (issue 20)"
  t_end: 6.5
  units: {speed: rpm, torque: N*m}
  speed_reference:
    - [0.0, 0.0]
    - [0.3, 0.0]
    - [0.8, 150.0]
  load_torque:
    - [0.0, 0.0]
    - [1.5, 0.0]
    - [1.5, 7.2]
    - [4.0, 7.2]
    - [4.0, -7.2]
  plant_events:
    - {t: 0.0, param: R_s, scale: 1.15, ramp: 0.0}
    - {t: 0.0, param: R_r, scale: 1.3, ramp: 0.0}
  sensor: {noise_std: 0.0, offset: [0.0, 0.0, 0.0], quantum: 0.0, seed: 1}
  windows:
    - {name: motoring_150rpm, t0: 3.0, t1: 4.0}
    - {name: regenerating_150rpm, t0: 5.5, t1: 6.5}
  load_steps: [1.5, 4.0]
