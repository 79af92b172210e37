"""The drive as a ROS 2 (rclpy) node network: thin adapters around the core blocks.

The nodes (one process each, the console scripts): ``plant``, ``inverter``,
``controller``, ``estimator``, ``scenario`` (owns the run); ``container`` runs them all in
one process; ``recorder`` writes bags; ``player`` plays samples into an estimator node
(for ``imdrive replay``). What they share, one concern per module:

* ``params``: ROS parameters with descriptors from the core's parameter table, validated
  by the core's rule (:func:`imdrive_ros.core.params.check_value`);
* ``ports``: the contract topics as a node sees them (QoS, message classes) and the
  lock-step input ports with their decoders and sanity limits;
* ``run_protocol``: the ``/drive/ready`` and ``/drive/run`` messages (start, end, abort);
* ``base``: :class:`~imdrive_ros.nodes.base.DriveNode` (lock-step by stamp, faults) and
  :class:`~imdrive_ros.nodes.base.RunOwner`;
* ``runtime``: executors, the spin loop, the Fast DDS profile, the console-script body;
* ``shm``: the stale Fast DDS shared-memory ports a killed process leaves, removed.

The wire format itself (CDR) is :mod:`imdrive_ros.wire`; topics and timing follow
docs/design.md §7. Nodes import the core, the wire codec and the bag writer, never the
simulator, the analysis or the CLI.
"""
