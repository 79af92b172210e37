# docs/evidence/pole_map.py, run asmo_unity: the ASMO with g = 1 (the first round's question)
/**:
  ros__parameters:
    estimator:
      flux_gain: unity
