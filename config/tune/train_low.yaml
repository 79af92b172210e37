sweep:
  name: train_low
  description: "training: 15/30/60 rpm at no load and half load (0.5-3 Hz), load steps, R_s +-10 %, sigma_i = 0.05 A; open-loop replays of sensored runs"
  kind: sensored
  observers: [asmo, mras, luenberger, ekf, smo]
  timeline: {ramp_rpm_s: 2880.0, t_load_ramp: 0.02, t_settle: 0.6, t_window: 0.4}
  axes:
    speed_rpm: [15.0, 30.0, 60.0]
    load_pu: [0.0, 0.5]
    plant_R_s: [0.9, 1.1]
    noise_std: [0.05]
    seed: [12]
