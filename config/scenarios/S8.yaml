# Scenario file; format: config/scenarios/README.md. Times in s from the start of magnetisation.
# Main-flux saturation (docs/design.md §1.1): the plant's stator inductance falls with the
# stator flux, L_s(psi_s) = L_su/(1 + (beta |psi_s|)^S). Seed-motor assumption (no measured
# curve): S = 7 and L_s 10 % below L_su at |psi_s| = 0.605 Wb (110 % of psi_s_nom), i.e.
# beta = 1.208 1/Wb. The drive runs at psi_s_nom + 10 % = 0.605 Wb (params overlay), on
# that knee; the controller and the observers keep the unsaturated nameplate model.
scenario:
  name: S8
  description: "Saturation: S1's rated speed step (0 -> 1440 rpm over 0.3-0.8 s, rated load 1.5-2.5 s) with the plant saturating (L_s -10 % at 0.605 Wb) and psi_s_nom +10 % (0.605 Wb); end 3.0 s"
  t_end: 3.0
  units: {speed: rpm, torque: N*m}
  speed_reference:
    - [0.0, 0.0]
    - [0.3, 0.0]
    - [0.8, 1440.0]
  load_torque:
    - [0.0, 0.0]
    - [1.5, 0.0]
    - [1.5, 7.2]
    - [2.5, 7.2]
    - [2.5, 0.0]
  plant_events: []
  sensor: {noise_std: 0.0, offset: [0.0, 0.0, 0.0], quantum: 0.0, seed: 1}
  plant:
    saturation: {S: 7, psi: 0.605, drop: 0.1}
  params: [flux_110.yaml]
  windows:
    - {name: noload_1440rpm, t0: 1.2, t1: 1.5}
    - {name: loaded_1440rpm, t0: 2.1, t1: 2.5}
  load_steps: [1.5]
