"""The whole graph in one process: bridge, trajectory and six limb controllers on one executor.

As ros2/examples' ``composed.py``: the node classes know nothing of each other and are the
same ones that run as separate processes; only the executor is shared.
"""

from __future__ import annotations

import sys
from functools import partial

from smc_stewart.nodes.bridge import BridgeNode
from smc_stewart.nodes.bridge import _shutdown as bridge_shutdown
from smc_stewart.nodes.common import parse_node_args, run_nodes
from smc_stewart.nodes.limb_controller import LimbControllerNode
from smc_stewart.nodes.messages import N_LIMBS
from smc_stewart.nodes.trajectory import TrajectoryNode


def main(argv=None) -> int:
    args = parse_node_args(
        'smc_stewart_composed',
        'bridge + trajectory + 6 limb controllers on one executor in one process',
        argv,
    )
    factories = [BridgeNode, TrajectoryNode]
    factories += [partial(LimbControllerNode, limb=i) for i in range(1, N_LIMBS + 1)]
    return run_nodes(factories, args, on_shutdown=bridge_shutdown)


if __name__ == '__main__':
    sys.exit(main())
