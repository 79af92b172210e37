sweep:
  name: val_closed_regen
  description: "validation: regeneration at 200/450 rpm, rated load steps, R_s +10 % and R_r +30 %, sigma_i = 0.05 A; closed loop sensorless"
  kind: sensorless
  observers: [asmo, mras, luenberger, ekf, smo]
  timeline: {ramp_rpm_s: 2880.0, t_load_ramp: 0.02, t_settle: 0.6, t_window: 0.4}
  axes:
    speed_rpm: [200.0, 450.0]
    load_pu: [-1.0]
    plant_R_s: [1.1]
    plant_R_r: [1.3]
    noise_std: [0.05]
    seed: [25]
