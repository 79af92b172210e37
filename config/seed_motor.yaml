# imdrive_ros defaults: the seed motor of docs/design.md §5.1 and every drive setting.
# A ROS 2 parameter file: `--ros-args --params-file config/seed_motor.yaml` for the nodes,
# `imdrive simulate --params FILE` overlays another file on top of this one.
# Floats are written with a dot (YAML 1.1 reads 1e-4 as a string).
#
# The plant beyond this nameplate model is scenario data (a scenario's `plant:` mapping,
# docs/design.md §1.1-1.2; the controller and the observers never see it). Assumed for the
# seed motor, no measured data: main-flux saturation S = 7 with L_s 10 % below its
# unsaturated value at |psi_s| = 0.605 Wb (110 % of psi_s_nom), beta = 1.208 1/Wb (S8);
# a 1.5 kW TEFC thermal model, R_th = 0.55 K/W stator, 1.6 K/W rotor (about 70 K rise on
# the rated copper losses 128 W and 45 W), time constants 20 and 30 min (S9, which gives
# the reasoning).
/**:
  ros__parameters:
    motor:                  # nominal T-equivalent circuit (what controller and estimators use)
      R_s: 1.54             # ohm
      R_r: 1.294            # ohm, referred to the stator
      L_s: 0.1004           # H
      L_r: 0.0969           # H
      L_m: 0.0915           # H
      n_p: 2                # pole pairs (4-pole)
      J: 0.015              # kg m^2, motor + coupled load
      B: 0.002              # N m s/rad
      n_rated: 1440.0       # rpm (rated point s = 4 %, 220 V line, 50 Hz)
      T_rated: 7.2          # N m
    drive:
      T_s: 1.0e-4           # s, control and sampling period (10 kHz)
      plant_substeps: 1     # RK4 substeps of the plant per period
    inverter:
      V_dc: 320.0           # V (SVPWM linear range V_dc/sqrt(3) = 184.8 V peak)
      t_d: 0.0              # s, dead time (0 = ideal average inverter)
      V_on: 0.0             # V, device on-state drop
      i_band: 0.1           # A, dead-time sign is linear within +-i_band of zero current
      trip_ratio: 1.3       # over-current trip at trip_ratio * controller.I_max
    controller:             # DSFOC (docs/design.md §2); gains follow from these bandwidths
      psi_s_nom: 0.55       # Wb peak, stator-flux reference
      I_max: 11.2           # A peak, current-reference limit (1.5 p.u.)
      alpha_s: 25.0         # rad/s, speed loop (2-DOF PI: k_t = a_s J, k_p = (a_s + a_i) J, k_i = a_s a_i J)
      alpha_i: 6.25         # rad/s (alpha_s / 4)
      alpha_psi: 30.0       # rad/s, flux loop (PI zero at 1/T_r)
      alpha_c: 1256.6370614359173   # rad/s = 2 pi 200 Hz, current loops
      T_max_pu: 2.0         # torque limit min(T_max_pu T_rated, pullout_margin T_pullout)
      pullout_margin: 0.9
      psi_ramp: 0.05        # s, flux-reference ramp at start-up
      t_magnetise: 0.25     # s, torque held at zero while the machine magnetises
      delay: 1              # samples of computation delay (interfaces.md default)
      angle_advance: 1.5    # voltage rotated by 1.5 T_s w_e (delay + ZOH)
      dead_time_comp: false
      field_weakening: false
      k_u: 0.9
      psi_ripple: 0.0       # flux-reference ripple (fraction) for R_r identification, 0 = off
      psi_ripple_hz: 2.0    # Hz
      flux_source: estimator   # estimator | internal (own current model on the speed feedback)
    estimator:              # docs/design.md §3; defaults of §3.7 (§6: what measurements changed)
      type: asmo            # asmo | current_model (sensored) | mras | luenberger | ekf | smo
      voltage_source: command   # command | applied
      psi_gate: 0.5         # adaptation gate at 0.5 psi_r_nom (relative, docs/design.md §3.6)
      gate_hysteresis: 0.1
      gate_hold: 0.2        # s
      K1: 10000.0           # A/s, current-SMO switching gain
      Phi: 2.0              # A, boundary layer (K1/Phi*T_s = 0.5 < 1)
      flux_gain: hybrid     # scheduled: eq. (13), pole at -lambda0 | unity: g = 1 | hybrid: g = 1 at low-f_e motoring, (13) elsewhere (docs/asmo_gain_choice.md)
      lambda0_ratio: 4.0    # lambda0 = 4 eta_nom = 53 1/s (also the floor of the speed observer's bandwidth)
      w_n: 31.41592653589793    # rad/s = 2 pi 5 Hz, corner of the R_s projection (R2); floor in the R_r/R_s regressors
      tau_z: 0.002          # s, low-pass z_f of the R_r/R_s regressors
      mech_ff: true         # mechanical model with J_hat = motor.J, B_hat = motor.B in the speed observer (R9)
      psi_min: 0.5          # fraction of psi_r_nom (0.25 Wb for the seed motor)
      ripple_rpm: 0.5       # rpm, target RMS of the noise ripple: bandwidth w_b from the measured noise (R4; 350 rad/s at 0.05 A)
      i_noise: 0.05         # A rms per phase, prior of the noise estimate (R1)
      tau_noise: 0.1        # s, averaging time of the noise estimate (R1)
      lambda_eta: 0.0       # R_r adaptation (16b) off until proven in closed loop
      eta_min: 0.3          # clamps of eta_hat, fractions of nominal
      eta_max: 3.0
      eta_w_min: 0.0        # R_r identification window |w_e_hat| >= eta_w_min (rad/s); 0 = always
      eta_T_min: 0.0        # ... and |T_e_hat| >= eta_T_min T_rated; 0 = always
      # baselines of docs/design.md §4 (estimator.type mras | luenberger | ekf | smo; `imdrive compare`)
      # MRAS: not the tuned values (2 pi 7 Hz, 50: flux error 9 % and mean error 2 rpm at 300-1440 rpm, docs/tuning.md)
      mras_w_c: 12.566370614359172  # rad/s = 2 pi 2 Hz, MRAS low-pass integrator / high-pass corner
      mras_alpha_w: 150.0   # 1/s, MRAS speed-loop bandwidth K_p (K_i = eta K_p)
      mras_psi_min: 0.5     # MRAS speed-law flux floor, fraction of psi_r_nom (as the ASMO's psi_min)
      luen_k: 1.5           # Luenberger poles at k x motor poles (Kubota gains)
      luen_w_lambda: 62.83185307179586  # rad/s = 2 pi 10 Hz: regeneration gain rotation saturates here; 0 = plain Kubota
      luen_w_s: 685.2       # rad/s, Luenberger speed-law rate: K_i = w_s/G, G = c/(k a1 + (k-1) eta) (3000 here)
      luen_rho_p: 0.1142    # Luenberger proportional share: K_p = rho_p/G (0.5 here)
      luen_psi_min: 0.5     # Luenberger speed-law flux floor, fraction of psi_r_nom (as the ASMO's psi_min)
      ekf_i_noise: 0.05     # A rms, EKF current-sensor noise: R = i_noise^2
      # EKF: not the tuned values (they diverge on the sample bag S2short's fast reversal, docs/tuning.md)
      ekf_v_noise: 1.4      # V rms over a sample, EKF voltage model error: q_i = (b T_s v_noise)^2 (1.0e-4 here)
      ekf_eta_noise: 0.04724  # EKF flux model error, relative eta error: q_psi = (eta_noise eta psi_r_nom T_s)^2 (1.0e-9 here)
      ekf_a_noise: 1.042    # EKF speed random walk, x rated acceleration: q_w = (a_noise n_p T_rated T_s/J)^2 (0.01 here)
      ekf_eta_rate: 0.0     # 1/s, EKF with R_r in its state (E6): R_r's relative rate of change, q_eta = (rate eta T_s)^2; 0 = off (the rule's value 0.005: docs/asmo_robustness.md §13)
      # textbook SMO: tuned by imdrive tune (ES-PSO, docs/tuning.md)
      smo_g: 0.835          # textbook SMO fixed flux gain (1: flux observer = current model, K2 = 0; before 1.0)
      smo_rho_p: 0.112      # textbook SMO one-sample loop gain of K_p: K_p = rho_p Phi/(c K1 T_s), < 1 (0.00332 here; before 0)
      smo_w_i: 7250.0       # rad/s, textbook SMO integral rate at the rated point: K_i = w_i/G_T (9.17 here; before 3953)
      smo_K1: 10000.0       # A/s, textbook SMO switching gain (its own since issue 17; the ASMO's value)
      smo_Phi: 2.0          # A, textbook SMO boundary layer (K1/Phi*T_s = 0.5 < 1)
      smo_tau_z: 0.002      # s, textbook SMO low-pass z_f of its law
      smo_psi_min: 0.5      # textbook SMO speed-law flux floor, fraction of psi_r_nom
      eta_law: "16b"        # R_r regressor: 16b (as written) | in_phase (docs/asmo_adaptation.md)
      eta_eps_max: 0.0      # ... and |eps_w| <= eta_eps_max (no speed-estimate transient); 0 = always
      eta_rate_max: 0.0     # slew limit of eta_hat, fraction of nominal per s; 0 = none
      lambda_Rs: 6.676986584107328   # on-line R_s estimate (R12), 1/s: w_q = eta_nom/2 of the seed motor (docs/asmo_robustness.md §10); 0 = off
      Rs_w_max: 31.41592653589793   # rad/s = 2 pi 5 Hz (w_n): R_s estimate only below this |w_e_hat|
