sweep:
  name: test_2p2kw_closed
  description: "test: the 2.2 kW motor, 30/288 rpm at 0.5, 1 and -1 rated load, load steps, sigma_i = 0.05 A; closed loop sensorless"
  kind: sensorless
  observers: [asmo, mras, luenberger, ekf, smo]
  timeline: {ramp_rpm_s: 2880.0, t_load_ramp: 0.02, t_settle: 0.6, t_window: 0.4}
  axes:
    motor: [../motor_2p2kw.yaml]
    speed_pu: [0.0208, 0.2]
    load_pu: [0.5, 1.0, -1.0]
    noise_std: [0.05]
    seed: [33]
