# Small spec for tests and a first try (8 cases, each 0.57 s simulated): two observers at
# two speeds and two loads, sensorless. Format: config/sweeps/README.md.
sweep:
  name: small
  description: "ASMO and MRAS, 150/300 rpm, no load and half rated load, short windows"
  kind: sensorless
  observers: [asmo, mras]
  timeline: {ramp_rpm_s: 6000.0, t_load_ramp: 0.02, t_settle: 0.05, t_window: 0.05}
  axes:
    speed_rpm: [150.0, 300.0]
    load_pu: [0.0, 0.5]
