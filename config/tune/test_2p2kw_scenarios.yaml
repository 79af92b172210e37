sweep:
  name: test_2p2kw_scenarios
  description: "test: the 2.2 kW motor, S1pu, S2-S4 and S5g (rpm and N m as written: 0.5 rated load), closed loop sensorless, sigma_i = 0.05 A"
  kind: sensorless
  observers: [asmo, mras, luenberger, ekf, smo]
  axes:
    motor: [../motor_2p2kw.yaml]
    scenario: [S1pu, S2, S3, S4, S5g]
    noise_std: [0.05]
    seed: [31]
