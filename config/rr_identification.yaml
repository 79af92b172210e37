# R_r identification run (overlay on config/seed_motor.yaml): the in-phase R_r law with a
# 10 % flux-reference ripple at 2 Hz. Measured with the speed law of issue 9
# (docs/design.md §6, `imdrive report` G6): from +-50 % detuning at 300 rpm and rated load
# (S5a/S5b) R_r_hat ends within 0.04 / 0.001 % of the plant's and the speed error at
# -0.007 / -0.006 rpm mean, 0.09 / 0.02 rpm RMS after 5 s (goal G6). Before that law, at
# 30 rpm it did not converge for both signs (docs/asmo_adaptation.md; not re-measured), so
# keep it for identification windows at |f_e| >= 5 Hz, not as the default.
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
