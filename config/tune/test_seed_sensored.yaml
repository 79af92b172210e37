sweep:
  name: test_seed_sensored
  description: "test: seed motor, 10/60/90/120/900 rpm at 0.6 and -0.8 rated load, load steps, R_s +5 % and R_r -15 %, sigma_i = 0.05 A; open-loop replays of sensored runs"
  kind: sensored
  observers: [asmo, mras, luenberger, ekf, smo]
  timeline: {ramp_rpm_s: 2880.0, t_load_ramp: 0.02, t_settle: 0.6, t_window: 0.4}
  axes:
    speed_rpm: [10.0, 60.0, 90.0, 120.0, 900.0]
    load_pu: [0.6, -0.8]
    plant_R_s: [1.05]
    plant_R_r: [0.85]
    noise_std: [0.05]
    seed: [34]
