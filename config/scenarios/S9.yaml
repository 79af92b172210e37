# Scenario file; format: config/scenarios/README.md. Times in s from the start of magnetisation.
# Thermal drift (docs/design.md §1.2): stator and rotor temperature rises heated by their
# copper losses, R_s = R_s,nom (1 + 0.00393 theta_s) (copper), R_r = R_r,nom (1 + 0.00403
# theta_r) (aluminium cage), the nameplate values taken at 20 °C. The run starts hot:
# stator +40 K (R_s x 1.157), rotor +75 K (R_r x 1.302); the controller and the observers
# keep the nameplate R_s, R_r.
# Seed-motor assumptions, a 1.5 kW TEFC motor (no measured data): rated copper losses
# from the T-model at 1440 rpm, 7.2 N*m, 0.55 Wb: P_s = 128 W, P_r = 45 W; a class-B rise
# (about 70 K) on these losses gives R_th_s = 0.55 K/W (70 K) and R_th_r = 1.6 K/W (72 K)
# (the iron and friction losses' heat folded in); winding and cage time constants of
# 20 and 30 min (typical of frame sizes 80-90, their iron and copper mass). The time
# constants are shortened 100x (tau_scale 0.01: 12 s and 18 s) so that the drift shows
# within the run's 10 s.
scenario:
  name: S9
  description: "Thermal drift: 0 -> 1440 rpm over 0.3-0.8 s, rated load (7.2 N*m) from 1.0 s to the end at 10 s; the motor starts hot (stator +40 K, rotor +75 K) and heats on, thermal time constants shortened 100x"
  t_end: 10.0
  units: {speed: rpm, torque: N*m}
  speed_reference:
    - [0.0, 0.0]
    - [0.3, 0.0]
    - [0.8, 1440.0]
  load_torque:
    - [0.0, 0.0]
    - [1.0, 0.0]
    - [1.0, 7.2]
  plant_events: []
  sensor: {noise_std: 0.0, offset: [0.0, 0.0, 0.0], quantum: 0.0, seed: 1}
  plant:
    thermal: {R_th_s: 0.55, R_th_r: 1.6, tau_s: 1200.0, tau_r: 1800.0, tau_scale: 0.01,
              theta_s0: 40.0, theta_r0: 75.0}
  windows:
    - {name: loaded_hot_start, t0: 2.0, t1: 3.0}
    - {name: loaded_hotter, t0: 9.0, t1: 10.0}
  load_steps: [1.0]
