"""imdrive_ros: a sensorless induction-motor drive as a ROS 2 Jazzy node network.

The physics and algorithms live in :mod:`imdrive_ros.core` (pure numpy, no ROS).
Everything else (bag I/O, offline simulator, CLI, nodes) is an adapter around it.
"""

__version__ = "0.1.0"
