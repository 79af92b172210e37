# Params overlay of scenario S8 (config/scenarios/S8.yaml): the stator-flux reference
# 10 % above the seed motor's psi_s_nom (0.55 Wb), on the knee of the saturation curve.
/**:
  ros__parameters:
    controller:
      psi_s_nom: 0.605      # Wb peak (1.1 x 0.55)
