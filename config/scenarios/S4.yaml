# Scenario file; format: config/scenarios/README.md. Times in s from the start of magnetisation.
scenario:
  name: S4
  description: "Zero speed command; rated load (7.2 N*m) step at 0.6 s (f_e = slip, about 2 Hz); end 2.0 s (goal G3)"
  t_end: 2.0
  units: {speed: rpm, torque: N*m}
  speed_reference:
    - [0.0, 0.0]
  load_torque:
    - [0.0, 0.0]
    - [0.6, 0.0]
    - [0.6, 7.2]
  plant_events: []
  sensor: {noise_std: 0.0, offset: [0.0, 0.0, 0.0], quantum: 0.0, seed: 1}
  windows:
    - {name: noload_0rpm, t0: 0.3, t1: 0.6}
    - {name: loaded_0rpm, t0: 1.0, t1: 2.0}
  load_steps: [0.6]
