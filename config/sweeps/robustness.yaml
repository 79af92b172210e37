# The robustness map of issue 11: where does each observer work, and where does it break?
# The ASMO and the four baselines, closed loop sensorless (each observer's speed is the
# feedback), on the seed motor (config/seed_motor.yaml defaults), over
#   speed    15-1440 rpm; 15/30/45/60 rpm are 0.5/1/1.5/2 Hz stator frequency at no load
#            (n_p = 2; under load the slip moves f_e by up to +-2 Hz: rated regeneration at
#            60 rpm is f_e ~ 0, unobservable for any fundamental-model estimator),
#   load     -rated ... +rated (-1 = regenerating: the load drives the shaft),
#   sigma_i  0 and 0.05 A per phase,
#   R_s      plant x0.9, x1.0, x1.1 against the model,
#   R_r      plant x0.7, x1.0, x1.3 against the model,
# full factorial: 9 speeds x 5 loads x 2 noise x 3 x 3 detuning = 810 points x 5 observers
# = 4050 cases of 1.7-2.2 s simulated (steady_timeline: ramp at 2880 rpm/s, load ramped
# in 0.1 s, 0.8 s settling, 0.4 s window). 18 heatmap sheets (noise x R_s x R_r).
# Run: imdrive sweep config/sweeps/robustness.yaml --out runs/robustness
# (or scripts/make_robustness_map.py). Format: config/sweeps/README.md.
sweep:
  name: robustness
  description: "ASMO and baselines, closed loop sensorless, seed motor: 15-1440 rpm x -rated..+rated load x sigma_i 0/0.05 A x R_s +-10 % x R_r +-30 %"
  kind: sensorless
  observers: [asmo, mras, luenberger, ekf, smo]
  timeline: {ramp_rpm_s: 2880.0, t_load_ramp: 0.1, t_settle: 0.8, t_window: 0.4}
  sampling: {mode: factorial}
  axes:
    speed_rpm: [15.0, 30.0, 45.0, 60.0, 150.0, 300.0, 600.0, 1000.0, 1440.0]
    load_pu: {from: -1.0, to: 1.0, num: 5}
    noise_std: [0.0, 0.05]
    plant_R_s: [0.9, 1.0, 1.1]
    plant_R_r: [0.7, 1.0, 1.3]
