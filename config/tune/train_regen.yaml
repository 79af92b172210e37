sweep:
  name: train_regen
  description: "training: regeneration at 150/300/600 rpm, rated load steps, R_r +-30 %, sigma_i = 0.05 A; open-loop replays of sensored runs"
  kind: sensored
  observers: [asmo, mras, luenberger, ekf, smo]
  timeline: {ramp_rpm_s: 2880.0, t_load_ramp: 0.02, t_settle: 0.6, t_window: 0.4}
  axes:
    speed_rpm: [150.0, 300.0, 600.0]
    load_pu: [-1.0]
    plant_R_r: [0.7, 1.3]
    noise_std: [0.05]
    seed: [13]
