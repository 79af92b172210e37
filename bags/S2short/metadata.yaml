rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data:
    imdrive.params: "/**:\n  ros__parameters:\n    motor:\n      R_s: 1.54\n     \
      \ R_r: 1.294\n      L_s: 0.1004\n      L_r: 0.0969\n      L_m: 0.0915\n    \
      \  n_p: 2\n      J: 0.015\n      B: 0.002\n      n_rated: 1440.0\n      T_rated:
      7.2\n    drive:\n      T_s: 0.0001\n      plant_substeps: 1\n    inverter:\n\
      \      V_dc: 320.0\n      t_d: 0.0\n      V_on: 0.0\n      i_band: 0.1\n   \
      \   trip_ratio: 1.3\n    controller:\n      psi_s_nom: 0.55\n      I_max: 11.2\n\
      \      alpha_s: 25.0\n      alpha_i: 6.25\n      alpha_psi: 30.0\n      alpha_c:
      1256.6370614359173\n      T_max_pu: 2.0\n      pullout_margin: 0.9\n      psi_ramp:
      0.05\n      t_magnetise: 0.25\n      delay: 1\n      angle_advance: 1.5\n  \
      \    dead_time_comp: false\n      field_weakening: false\n      k_u: 0.9\n \
      \     psi_ripple: 0.0\n      psi_ripple_hz: 2.0\n      flux_source: estimator\n\
      \    estimator:\n      type: asmo\n      voltage_source: command\n      psi_gate:
      0.5\n      gate_hysteresis: 0.1\n      gate_hold: 0.2\n      K1: 10000.0\n \
      \     Phi: 2.0\n      flux_gain: hybrid\n      lambda0_ratio: 4.0\n      alpha_w:
      130.0\n      w_n: 31.41592653589793\n      tau_z: 0.002\n      K_ix: 100.0\n\
      \      w_fade: 31.41592653589793\n      tau_leak: 0.05\n      mech_ff: true\n\
      \      k_tau: 5.0\n      k_taux: 2.0\n      psi_min: 0.5\n      lambda_eta:
      0.0\n      eta_min: 0.3\n      eta_max: 3.0\n      k_tau_hi: 80.0\n      k_taup:
      1.0\n      w_tau_lo: 31.41592653589793\n      w_tau_hi: 62.83185307179586\n\
      \      eta_w_min: 0.0\n      eta_T_min: 0.0\n      mras_w_c: 12.566370614359172\n\
      \      mras_alpha_w: 150.0\n      luen_k: 1.5\n      luen_w_lambda: 62.83185307179586\n\
      \      luen_K_p: 0.5\n      luen_K_i: 3000.0\n      ekf_R: 0.0025\n      ekf_q_i:
      0.0001\n      ekf_q_psi: 1.0e-09\n      ekf_q_w: 0.01\n      smo_g: 1.0\n  \
      \    smo_K_p: 0.0\n      smo_K_i: 5.0\n      eta_law: 16b\n      eta_eps_max:
      0.0\n      eta_rate_max: 0.0\n      lambda_Rs: 0.0\n      Rs_w_max: 31.41592653589793\n"
    imdrive.scenario: "scenario:\n  name: S2short\n  description: \"S2 shortened:
      0 -> 1000 rpm over 0.3-0.6 s; 50 % load (3.6 N*m) step at 0.7 s; reversal 1000
      -> -1000 rpm over 0.9-1.3 s; end 1.6 s\"\n  t_end: 1.6\n  units: {speed: rpm,
      torque: N*m}\n  speed_reference: [[0.0, 0.0], [0.3, 0.0], [0.6, 1000.0], [0.9,
      1000.0], [1.3, -1000.0]]\n  load_torque: [[0.0, 0.0], [0.7, 0.0], [0.7, 3.6]]\n\
      \  plant_events: []\n  sensor: {noise_std: 0.0, offset: [0.0, 0.0, 0.0], quantum:
      0.0, seed: 1}\n  windows:\n    - {name: loaded_1000rpm, t0: 0.8, t1: 0.9}\n\
      \    - {name: loaded_regen_m1000rpm, t0: 1.45, t1: 1.6}\n  load_steps: [0.7]\n"
  duration:
    nanoseconds: 1600000000
  files:
  - duration:
      nanoseconds: 1600000000
    message_count: 208016
    path: S2short.mcap
    starting_time:
      nanoseconds_since_epoch: 0
  message_count: 208016
  relative_file_paths:
  - S2short.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 0
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 16001
    topic_metadata:
      name: /drive/speed_reference
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 854775807
          sec: 9223372036
        depth: 0
        durability: volatile
        history: unknown
        lifespan:
          nsec: 854775807
          sec: 9223372036
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 854775807
          sec: 9223372036
        reliability: reliable
      serialization_format: cdr
      type: sensor_msgs/msg/JointState
      type_description_hash: 
        RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e
  - message_count: 16001
    topic_metadata:
      name: /drive/load_torque
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 854775807
          sec: 9223372036
        depth: 0
        durability: volatile
        history: unknown
        lifespan:
          nsec: 854775807
          sec: 9223372036
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 854775807
          sec: 9223372036
        reliability: reliable
      serialization_format: cdr
      type: geometry_msgs/msg/WrenchStamped
      type_description_hash: 
        RIHS01_8dc3deaf06b2ab281f9f9a742a8961c328ca7cec16e3fd6586d3a5c83fa78f77
  - message_count: 16001
    topic_metadata:
      name: /motor/phase_currents
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 854775807
          sec: 9223372036
        depth: 0
        durability: volatile
        history: unknown
        lifespan:
          nsec: 854775807
          sec: 9223372036
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 854775807
          sec: 9223372036
        reliability: reliable
      serialization_format: cdr
      type: geometry_msgs/msg/Vector3Stamped
      type_description_hash: 
        RIHS01_d4829622288cbb443886e7ea94ea5671a3b1be6bab4ad04224432a65f7d7887a
  - message_count: 16001
    topic_metadata:
      name: /motor/joint_state
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 854775807
          sec: 9223372036
        depth: 0
        durability: volatile
        history: unknown
        lifespan:
          nsec: 854775807
          sec: 9223372036
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 854775807
          sec: 9223372036
        reliability: reliable
      serialization_format: cdr
      type: sensor_msgs/msg/JointState
      type_description_hash: 
        RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e
  - message_count: 16001
    topic_metadata:
      name: /motor/rotor_flux
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 854775807
          sec: 9223372036
        depth: 0
        durability: volatile
        history: unknown
        lifespan:
          nsec: 854775807
          sec: 9223372036
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 854775807
          sec: 9223372036
        reliability: reliable
      serialization_format: cdr
      type: geometry_msgs/msg/Vector3Stamped
      type_description_hash: 
        RIHS01_d4829622288cbb443886e7ea94ea5671a3b1be6bab4ad04224432a65f7d7887a
  - message_count: 16001
    topic_metadata:
      name: /clock
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 854775807
          sec: 9223372036
        depth: 0
        durability: volatile
        history: unknown
        lifespan:
          nsec: 854775807
          sec: 9223372036
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 854775807
          sec: 9223372036
        reliability: reliable
      serialization_format: cdr
      type: rosgraph_msgs/msg/Clock
      type_description_hash: 
        RIHS01_692f7a66e93a3c83e71765d033b60349ba68023a8c689a79e48078bcb5c58564
  - message_count: 16001
    topic_metadata:
      name: /controller/voltage_command
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 854775807
          sec: 9223372036
        depth: 0
        durability: volatile
        history: unknown
        lifespan:
          nsec: 854775807
          sec: 9223372036
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 854775807
          sec: 9223372036
        reliability: reliable
      serialization_format: cdr
      type: geometry_msgs/msg/Vector3Stamped
      type_description_hash: 
        RIHS01_d4829622288cbb443886e7ea94ea5671a3b1be6bab4ad04224432a65f7d7887a
  - message_count: 16001
    topic_metadata:
      name: /estimator/joint_state
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 854775807
          sec: 9223372036
        depth: 0
        durability: volatile
        history: unknown
        lifespan:
          nsec: 854775807
          sec: 9223372036
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 854775807
          sec: 9223372036
        reliability: reliable
      serialization_format: cdr
      type: sensor_msgs/msg/JointState
      type_description_hash: 
        RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e
  - message_count: 16001
    topic_metadata:
      name: /estimator/rotor_flux
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 854775807
          sec: 9223372036
        depth: 0
        durability: volatile
        history: unknown
        lifespan:
          nsec: 854775807
          sec: 9223372036
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 854775807
          sec: 9223372036
        reliability: reliable
      serialization_format: cdr
      type: geometry_msgs/msg/Vector3Stamped
      type_description_hash: 
        RIHS01_d4829622288cbb443886e7ea94ea5671a3b1be6bab4ad04224432a65f7d7887a
  - message_count: 16001
    topic_metadata:
      name: /estimator/rotor_resistance
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 854775807
          sec: 9223372036
        depth: 0
        durability: volatile
        history: unknown
        lifespan:
          nsec: 854775807
          sec: 9223372036
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 854775807
          sec: 9223372036
        reliability: reliable
      serialization_format: cdr
      type: geometry_msgs/msg/Vector3Stamped
      type_description_hash: 
        RIHS01_d4829622288cbb443886e7ea94ea5671a3b1be6bab4ad04224432a65f7d7887a
  - message_count: 16001
    topic_metadata:
      name: /estimator/stator_current
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 854775807
          sec: 9223372036
        depth: 0
        durability: volatile
        history: unknown
        lifespan:
          nsec: 854775807
          sec: 9223372036
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 854775807
          sec: 9223372036
        reliability: reliable
      serialization_format: cdr
      type: geometry_msgs/msg/Vector3Stamped
      type_description_hash: 
        RIHS01_d4829622288cbb443886e7ea94ea5671a3b1be6bab4ad04224432a65f7d7887a
  - message_count: 16001
    topic_metadata:
      name: /estimator/stator_flux
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 854775807
          sec: 9223372036
        depth: 0
        durability: volatile
        history: unknown
        lifespan:
          nsec: 854775807
          sec: 9223372036
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 854775807
          sec: 9223372036
        reliability: reliable
      serialization_format: cdr
      type: geometry_msgs/msg/Vector3Stamped
      type_description_hash: 
        RIHS01_d4829622288cbb443886e7ea94ea5671a3b1be6bab4ad04224432a65f7d7887a
  - message_count: 3
    topic_metadata:
      name: /estimator/health
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 854775807
          sec: 9223372036
        depth: 0
        durability: volatile
        history: unknown
        lifespan:
          nsec: 854775807
          sec: 9223372036
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 854775807
          sec: 9223372036
        reliability: reliable
      serialization_format: cdr
      type: diagnostic_msgs/msg/DiagnosticArray
      type_description_hash: 
        RIHS01_5a8a36efb05fb25070fa0fb3810290c0e6cd4862b54a8fb975a1ee8dc55a333e
  - message_count: 16001
    topic_metadata:
      name: /inverter/phase_voltages
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 854775807
          sec: 9223372036
        depth: 0
        durability: volatile
        history: unknown
        lifespan:
          nsec: 854775807
          sec: 9223372036
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 854775807
          sec: 9223372036
        reliability: reliable
      serialization_format: cdr
      type: geometry_msgs/msg/Vector3Stamped
      type_description_hash: 
        RIHS01_d4829622288cbb443886e7ea94ea5671a3b1be6bab4ad04224432a65f7d7887a
  version: 9
