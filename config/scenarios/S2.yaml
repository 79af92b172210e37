# Scenario file; format: config/scenarios/README.md. Times in s from the start of magnetisation.
# The load is an active constant torque: at -1000 rpm it drives the shaft (regeneration).
# No no-load window: the load arrives only 0.2 s after the end of the first ramp.
scenario:
  name: S2
  description: "Speed reversal: 0 -> 1000 rpm over 0.3-0.8 s; 50 % load (3.6 N*m) step at 1.0 s; reversal 1000 -> -1000 rpm over 1.5-2.5 s; end 3.5 s"
  t_end: 3.5
  units: {speed: rpm, torque: N*m}
  speed_reference:
    - [0.0, 0.0]
    - [0.3, 0.0]
    - [0.8, 1000.0]
    - [1.5, 1000.0]
    - [2.5, -1000.0]
  load_torque:
    - [0.0, 0.0]
    - [1.0, 0.0]
    - [1.0, 3.6]
  plant_events: []
  sensor: {noise_std: 0.0, offset: [0.0, 0.0, 0.0], quantum: 0.0, seed: 1}
  windows:
    - {name: loaded_1000rpm, t0: 1.4, t1: 1.5}
    - {name: loaded_regen_m1000rpm, t0: 2.9, t1: 3.5}
  load_steps: [1.0]
