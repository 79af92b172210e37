sweep:
  name: val_scenarios
  description: "validation: S1-S4 and S5g with R_r -30 %, closed loop sensorless, sigma_i = 0.05 A (another seed)"
  kind: sensorless
  observers: [asmo, mras, luenberger, ekf, smo]
  axes:
    scenario: [S1, S2, S3, S4, S5g]
    plant_R_r: [0.7]
    noise_std: [0.05]
    seed: [21]
