sweep:
  name: test_seed_closed
  description: "test: seed motor, 10/90/1000 rpm at 0.6 and -0.8 rated load, load steps, R_s -5 % and R_r +15 %, sigma_i = 0.05 A; closed loop sensorless"
  kind: sensorless
  observers: [asmo, mras, luenberger, ekf, smo]
  timeline: {ramp_rpm_s: 2880.0, t_load_ramp: 0.02, t_settle: 0.6, t_window: 0.4}
  axes:
    speed_rpm: [10.0, 90.0, 1000.0]
    load_pu: [0.6, -0.8]
    plant_R_s: [0.95]
    plant_R_r: [1.15]
    noise_std: [0.05]
    seed: [35]
