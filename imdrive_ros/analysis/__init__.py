"""Analysis of runs and bags (no ROS except :mod:`.replay`, which drives live nodes).

Rooms, one concern each:

- :mod:`.inputs`: bag -> arrays (``load_inputs``, ``clean_stamps``: the bad-input rules
  shared by compare and replay);
- :mod:`.windows`: steady windows (given, the scenario's, or detected);
- :mod:`.run`: the observer loop over one bag (``run_observer``);
- :mod:`.score`: typed result records of the comparison (``ObserverScore``, ``BagResult``,
  ``CompareResult``), from the metrics of :mod:`imdrive_ros.core.metrics`;
- :mod:`.render`: the comparison as JSON, markdown and plots; :mod:`.jsonout`: strict JSON;
- :mod:`.compare`: ``compare()`` over bags (inputs -> run -> score -> render);
- :mod:`.summary`: metrics, text summary and plot of one simulated run;
- :mod:`.experiments`: the measurement runs of the goals (G1, G3-G5, gate);
- :mod:`.report`: ``imdrive report`` (S1-S6 and the goals G1-G7);
- :mod:`.replay`: a bag played through a live estimator node (``imdrive replay``).

The command line (argument parsing, printing, exit codes) is :mod:`imdrive_ros.cli`.
"""
