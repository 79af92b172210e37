sweep:
  name: train_closed_low
  description: "training: 30/45 rpm at no load and rated load, load steps, R_s -10 % and R_r +30 %, sigma_i = 0.05 A; closed loop sensorless"
  kind: sensorless
  observers: [asmo, mras, luenberger, ekf, smo]
  timeline: {ramp_rpm_s: 2880.0, t_load_ramp: 0.02, t_settle: 0.6, t_window: 0.4}
  axes:
    speed_rpm: [30.0, 45.0]
    load_pu: [0.0, 1.0]
    plant_R_s: [0.9]
    plant_R_r: [1.3]
    noise_std: [0.05]
    seed: [14]
