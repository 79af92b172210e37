imdrive.params: |
  /**:
    ros__parameters:
      motor:
        R_s: 1.54
        R_r: 1.294
        L_s: 0.1004
        L_r: 0.0969
        L_m: 0.0915
        n_p: 2
        J: 0.015
        B: 0.002
        n_rated: 1440.0
        T_rated: 7.2
      drive:
        T_s: 0.0001
        plant_substeps: 1
      inverter:
        V_dc: 320.0
        t_d: 0.0
        V_on: 0.0
        i_band: 0.1
        trip_ratio: 1.3
      controller:
        psi_s_nom: 0.55
        I_max: 11.2
        alpha_s: 25.0
        alpha_i: 6.25
        alpha_psi: 30.0
        alpha_c: 1256.6370614359173
        T_max_pu: 2.0
        pullout_margin: 0.9
        psi_ramp: 0.05
        t_magnetise: 0.25
        delay: 1
        angle_advance: 1.5
        dead_time_comp: false
        field_weakening: false
        k_u: 0.9
        psi_ripple: 0.0
        psi_ripple_hz: 2.0
        flux_source: estimator
      estimator:
        type: asmo
        voltage_source: command
        psi_gate: 0.5
        gate_hysteresis: 0.1
        gate_hold: 0.2
        K1: 10000.0
        Phi: 2.0
        flux_gain: hybrid
        lambda0_ratio: 4.0
        alpha_w: 130.0
        w_n: 31.41592653589793
        tau_z: 0.002
        K_ix: 100.0
        w_fade: 31.41592653589793
        tau_leak: 0.05
        mech_ff: true
        k_tau: 5.0
        k_taux: 2.0
        psi_min: 0.5
        lambda_eta: 0.0
        eta_min: 0.3
        eta_max: 3.0
        k_tau_hi: 80.0
        k_taup: 1.0
        w_tau_lo: 31.41592653589793
        w_tau_hi: 62.83185307179586
        eta_w_min: 0.0
        eta_T_min: 0.0
        mras_w_c: 12.566370614359172
        mras_alpha_w: 150.0
        luen_k: 1.5
        luen_w_lambda: 62.83185307179586
        luen_K_p: 0.5
        luen_K_i: 3000.0
        ekf_R: 0.0025
        ekf_q_i: 0.0001
        ekf_q_psi: 1.0e-09
        ekf_q_w: 0.01
        smo_g: 1.0
        smo_K_p: 0.0
        smo_K_i: 5.0
        eta_law: 16b
        eta_eps_max: 0.0
        eta_rate_max: 0.0
        lambda_Rs: 0.0
        Rs_w_max: 31.41592653589793
imdrive.scenario: |
  scenario:
    name: S4short
    description: "S4 shortened: zero speed command; rated load (7.2 N*m) step at 0.6 s; end 1.5 s"
    t_end: 1.5
    units: {speed: rpm, torque: N*m}
    speed_reference: [[0.0, 0.0]]
    load_torque: [[0.0, 0.0], [0.6, 0.0], [0.6, 7.2]]
    plant_events: []
    sensor: {noise_std: 0.0, offset: [0.0, 0.0, 0.0], quantum: 0.0, seed: 1}
    windows:
      - {name: noload_0rpm, t0: 0.3, t1: 0.6}
      - {name: loaded_0rpm, t0: 1.0, t1: 1.5}
    load_steps: [0.6]
