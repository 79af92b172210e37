# The public 2.2 kW, 400 V, 50 Hz, 4-pole motor of motulator (docs/design.md §5.1), overlaid
# on config/seed_motor.yaml. Its inverse-Gamma data (R_s 3.7, R_R 2.1, L_sigma 21 mH,
# L_M 224 mH) taken as a T-model with L_r = L_m: L_m = L_r = L_M, L_s = L_M + L_sigma,
# R_r = R_R. Controller gains follow from the same bandwidth formulas as the seed motor,
# and so does every constant of the ASMO's speed law (docs/design.md §3.7): nothing else
# needs to change for this motor.
/**:
  ros__parameters:
    motor:
      R_s: 3.7
      R_r: 2.1
      L_s: 0.245
      L_r: 0.224
      L_m: 0.224
      n_p: 2
      J: 0.015
      B: 0.0
      n_rated: 1439.0       # rpm = 2.2 kW / 14.6 N m
      T_rated: 14.6
    inverter:
      V_dc: 540.0           # V_max = 311.8 V peak < 326 V the rated point needs at 1.04 Wb
    controller:
      psi_s_nom: 1.04
      I_max: 10.6
      field_weakening: true # so the rated point fits the linear range (psi_s_ref ~0.89 Wb there)
