# Params overlay of scenario S7c (config/scenarios/S7c.yaml): a 2 us dead time, the
# controller's dead-time compensation on (by the measured current sign).
/**:
  ros__parameters:
    inverter:
      t_d: 2.0e-6           # s
    controller:
      dead_time_comp: true
