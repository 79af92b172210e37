# The realistic map of issue 20 (item 5): how often does each observer keep the speed when
# the motor, the sensor and the inverter are all a little off, as on a real drive?
# The ASMO and the four baselines, closed loop sensorless (each observer's speed is the
# feedback), on the seed motor (config/seed_motor.yaml defaults), Monte Carlo: N = 300
# draws (numpy default_rng(1)), every observer on the same draws (1500 cases). Each draw
# picks every axis independently:
#   speed     15-1440 rpm, log-uniform (as dense per decade at 15-60 rpm as at 150-1440),
#   load      -rated ... +rated, uniform (-1 = regenerating),
#   sigma_i   0-0.08 A per phase, uniform; quantisation 0 or 0.01 A; phase a's offset 0 or
#             0.03 A; the noise seed 1-10000 (each draw its own noise realisation),
#   R_s       plant x0.8-1.2 against the model, R_r x0.7-1.4, L_m x0.9-1.1 (leakages held),
#             J x0.5-3 (log-uniform), all uniform unless stated,
#   inverter  dead time 0 or 2 us, the controller's dead-time compensation off or on;
#             cycle-averaged or carrier PWM (single update: the plant switches, docs/design.md
#             §1.3); main-flux saturation off or on (the seed motor's curve, S = 7, L_s -10 %
#             at 0.605 Wb, §1.1).
# The timeline and steady window are config/sweeps/robustness.yaml's (ramp at 2880 rpm/s,
# load ramped in 0.1 s, 0.8 s settling, 0.4 s window; 1.7-2.2 s per case), so the two maps
# are comparable; the controller and the observers keep the nameplate model throughout.
# Run: imdrive sweep config/sweeps/realism.yaml --out runs/realism_seed1 --workers 2
# (a few minutes: a case is ~0.05 s of CPU), then scripts/make_realism_map.py runs/realism_seed1.
# The held-out seed: the same file with sampling.seed 2 (scripts/make_realism_map.py --seed 2).
sweep:
  name: realism
  description: "ASMO and baselines, closed loop sensorless, seed motor, Monte Carlo N = 300 (seed 1): speed 15-1440 rpm, load -1..1 pu, sigma_i 0-0.08 A, quantum 0/0.01 A, offset 0/0.03 A, R_s 0.8-1.2, R_r 0.7-1.4, L_m 0.9-1.1, J x0.5-3, t_d 0/2 us, compensation off/on, carrier PWM off/on, saturation off/on"
  kind: sensorless
  observers: [asmo, mras, luenberger, ekf, smo]
  timeline: {ramp_rpm_s: 2880.0, t_load_ramp: 0.1, t_settle: 0.8, t_window: 0.4}
  sampling: {mode: monte_carlo, n: 300, seed: 1}
  axes:
    speed_rpm: {from: 15.0, to: 1440.0, log: true}
    load_pu: {from: -1.0, to: 1.0}
    noise_std: {from: 0.0, to: 0.08}
    quantum: [0.0, 0.01]
    offset_a: [0.0, 0.03]
    seed: {from: 1, to: 10000}
    plant_R_s: {from: 0.8, to: 1.2}
    plant_R_r: {from: 0.7, to: 1.4}
    plant_L_m: {from: 0.9, to: 1.1}
    plant_J: {from: 0.5, to: 3.0, log: true}
    inverter.t_d: [0.0, 2.0e-6]
    controller.dead_time_comp: [false, true]
    plant_pwm: [average, single]
    plant_saturation: [false, true]
