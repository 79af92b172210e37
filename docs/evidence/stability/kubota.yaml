# docs/evidence/pole_map.py, run luenberger_kubota: plain Kubota gains (no regeneration rotation)
/**:
  ros__parameters:
    estimator:
      luen_w_lambda: 0.0
