sweep:
  name: test_seed_scenarios
  description: "test: seed motor, S5a/S5b (R_r +-50 % at 300 rpm) and S6 (regeneration at 60 rpm, f_e ~ 0: the band), closed loop sensorless, sigma_i = 0.05 A"
  kind: sensorless
  observers: [asmo, mras, luenberger, ekf, smo]
  axes:
    scenario: [S5a, S5b, S6]
    noise_std: [0.05]
    seed: [36]
