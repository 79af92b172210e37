sweep:
  name: train_closed_regen
  description: "training: regeneration at 150/600 rpm, half-load steps, R_s +10 % and R_r -30 %, sigma_i = 0.05 A; closed loop sensorless"
  kind: sensorless
  observers: [asmo, mras, luenberger, ekf, smo]
  timeline: {ramp_rpm_s: 2880.0, t_load_ramp: 0.02, t_settle: 0.6, t_window: 0.4}
  axes:
    speed_rpm: [150.0, 600.0]
    load_pu: [-0.5]
    plant_R_s: [1.1]
    plant_R_r: [0.7]
    noise_std: [0.05]
    seed: [15]
