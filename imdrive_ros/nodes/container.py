"""All drive nodes in one process on one executor (like a component container).

    python -m imdrive_ros.nodes.container [--live] [--executor events|single] --ros-args \\
        --params-file config/seed_motor.yaml -p scenario:=S1 -p mode:=sensored

The ``--ros-args`` apply to every node (only the nodes that declare a name use it).
``--live``: the ``live`` run owner (references from the command topics) instead of the
``scenario`` node.
"""

from __future__ import annotations

import sys

from .controller import ControllerNode
from .estimator import EstimatorNode
from .inverter import InverterNode
from .live import LiveNode
from .plant import PlantNode
from .runtime import node_main
from .scenario import ScenarioNode

NODE_CLASSES = (ScenarioNode, PlantNode, InverterNode, ControllerNode, EstimatorNode)
LIVE_NODE_CLASSES = (LiveNode, *NODE_CLASSES[1:])


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv if argv is None else argv)
    live = (
        "--live" in argv[: argv.index("--ros-args")] if "--ros-args" in argv else "--live" in argv
    )
    if live:
        argv.remove("--live")
    return node_main(list(LIVE_NODE_CLASSES if live else NODE_CLASSES), argv)


if __name__ == "__main__":
    sys.exit(main())
