sweep:
  name: train_scenarios
  description: "training: the project's scenarios S1-S4 and S5e/S5f (R_s +-10 %), closed loop sensorless, sigma_i = 0.05 A"
  kind: sensorless
  observers: [asmo, mras, luenberger, ekf, smo]
  axes:
    scenario: [S1, S2, S3, S4, S5e, S5f]
    noise_std: [0.05]
    seed: [11]
