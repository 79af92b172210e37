"""All drive nodes in one process on one executor (like a component container).

    python -m imdrive_ros.nodes.container [--executor events|single] --ros-args \\
        --params-file config/seed_motor.yaml -p scenario:=S1 -p mode:=sensored

The ``--ros-args`` apply to every node (only the nodes that declare a name use it).
"""

from __future__ import annotations

import sys

from .controller import ControllerNode
from .estimator import EstimatorNode
from .inverter import InverterNode
from .plant import PlantNode
from .runtime import node_main
from .scenario import ScenarioNode

NODE_CLASSES = (ScenarioNode, PlantNode, InverterNode, ControllerNode, EstimatorNode)


def main(argv=None) -> int:
    return node_main(list(NODE_CLASSES), argv)


if __name__ == "__main__":
    sys.exit(main())
