sweep:
  name: val_low
  description: "validation: 20/40/75 rpm at 0.1 and 0.75 rated load, load steps, R_s +10 % and R_r +30 %, sigma_i = 0.05 A; open-loop replays of sensored runs"
  kind: sensored
  observers: [asmo, mras, luenberger, ekf, smo]
  timeline: {ramp_rpm_s: 2880.0, t_load_ramp: 0.02, t_settle: 0.6, t_window: 0.4}
  axes:
    speed_rpm: [20.0, 40.0, 75.0]
    load_pu: [0.1, 0.75]
    plant_R_s: [1.1]
    plant_R_r: [1.3]
    noise_std: [0.05]
    seed: [22]
