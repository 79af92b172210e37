sweep:
  name: test_2p2kw_sensored
  description: "test: the 2.2 kW motor, 15/60/288/576 rpm (0.0104-0.4 pu) at 0, 0.5, 1 and -1 rated load, load steps, sigma_i = 0.05 A; open-loop replays of sensored runs"
  kind: sensored
  observers: [asmo, mras, luenberger, ekf, smo]
  timeline: {ramp_rpm_s: 2880.0, t_load_ramp: 0.02, t_settle: 0.6, t_window: 0.4}
  axes:
    motor: [../motor_2p2kw.yaml]
    speed_pu: [0.0104, 0.0417, 0.2, 0.4]
    load_pu: [0.0, 0.5, 1.0, -1.0]
    noise_std: [0.05]
    seed: [32]
