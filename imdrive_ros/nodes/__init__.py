"""The drive as a ROS 2 (rclpy) node network: thin adapters around the core blocks.

``plant``, ``inverter``, ``controller``, ``estimator``, ``scenario`` (one process each, the
console scripts), ``container`` (all in one process), ``recorder`` (bags), ``launcher``
(``imdrive launch``); ``lockstep`` holds what they share: parameters with descriptors,
sample matching by stamp, the start and end of a run, faults. Topics and timing follow
interfaces.md.
"""
