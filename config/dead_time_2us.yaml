# Params overlay of scenario S7 (config/scenarios/S7.yaml): a 2 us dead time, the
# controller's dead-time compensation off.
/**:
  ros__parameters:
    inverter:
      t_d: 2.0e-6           # s
    controller:
      dead_time_comp: false
