# R_r identification run (overlay on config/seed_motor.yaml): the in-phase R_r law with a
# 10 % flux-reference ripple at 2 Hz. Measured (docs/asmo_adaptation.md): from +-50 %
# detuning at 300 rpm and rated load R_r_hat ends at 1.49 / 0.51 of nominal and the speed
# error within 1 rpm after 5 s (goal G6); at 30 rpm it does not converge for both signs,
# so keep it for identification windows at |f_e| >= 5 Hz, not as the default.
/**:
  ros__parameters:
    controller:
      psi_ripple: 0.1
      psi_ripple_hz: 2.0
    estimator:
      lambda_eta: 2000.0
      eta_law: in_phase
      eta_rate_max: 0.25
      eta_w_min: 31.41592653589793
