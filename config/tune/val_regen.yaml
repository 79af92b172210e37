sweep:
  name: val_regen
  description: "validation: regeneration at 200/450 rpm, 0.75 rated load steps, R_s -10 %, R_r +-30 %, sigma_i = 0.05 A; open-loop replays of sensored runs"
  kind: sensored
  observers: [asmo, mras, luenberger, ekf, smo]
  timeline: {ramp_rpm_s: 2880.0, t_load_ramp: 0.02, t_settle: 0.6, t_window: 0.4}
  axes:
    speed_rpm: [200.0, 450.0]
    load_pu: [-0.75]
    plant_R_s: [0.9]
    plant_R_r: [0.7, 1.3]
    noise_std: [0.05]
    seed: [23]
