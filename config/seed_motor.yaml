# imdrive_ros defaults: the seed motor of the design note (§5.1) and every drive setting.
# A ROS 2 parameter file: `--ros-args --params-file config/seed_motor.yaml` for the nodes,
# `imdrive simulate --params FILE` overlays another file on top of this one.
# Floats are written with a dot (YAML 1.1 reads 1e-4 as a string).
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
    controller:             # DSFOC (design note §2); gains follow from these bandwidths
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
    estimator:              # design note §3; defaults of §3.7
      type: asmo            # asmo | current_model (sensored: flux from the measured speed)
      voltage_source: command   # command | applied
      psi_gate: 0.5         # adaptation gate at 0.5 psi_r_nom (relative, design note §3.6)
      gate_hysteresis: 0.1
      gate_hold: 0.2        # s
      K1: 10000.0           # A/s, current-SMO switching gain
      Phi: 2.0              # A, boundary layer (K1/Phi*T_s = 0.5 < 1)
      flux_gain: scheduled  # scheduled: eq. (13), pole at -lambda0 | unity: g = 1
      lambda0_ratio: 4.0    # lambda0 = 4 eta_nom = 53 1/s
      alpha_w: 130.0        # rad/s: K_pw = alpha_w/c = 1.9, K_iw = lambda0 K_pw = 100
      w_n: 31.41592653589793    # rad/s = 2 pi 5 Hz, projection-gain floor
      tau_z: 0.002          # s, low-pass of z for adaptation
      K_ix: 100.0           # cross channel
      w_fade: 31.41592653589793 # rad/s = 2 pi 5 Hz
      tau_leak: 0.05        # s
      mech_ff: true         # mechanical feed-forward with J_hat = motor.J, B_hat = motor.B
      k_tau: 5.0
      k_taux: 2.0
      psi_min: 0.5          # fraction of psi_r_nom (0.25 Wb for the seed motor)
      lambda_eta: 0.0       # R_r adaptation (16b) off until proven in closed loop
      eta_min: 0.3          # clamps of eta_hat, fractions of nominal
      eta_max: 3.0
