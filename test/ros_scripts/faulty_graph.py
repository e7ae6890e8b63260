"""Test helper process: the composed graph with one limb controller whose callback raises.

Usage: faulty_graph.py LIMB AFTER_SAMPLES [ROS args...]

The same container as ``smc_stewart.nodes.composed`` (intra-process delivery, faults
isolated), except that the controller of LIMB raises ``ValueError`` from its state callback
at its AFTER_SAMPLES-th sample, as a bug in a node would.
"""

import sys
from functools import partial

from smc_stewart.nodes import composed, intra_process
from smc_stewart.nodes.bridge import BridgeNode
from smc_stewart.nodes.bridge import _shutdown as bridge_shutdown
from smc_stewart.nodes.common import run_nodes
from smc_stewart.nodes.limb_controller import LimbControllerNode
from smc_stewart.nodes.trajectory import TrajectoryNode


class FaultyController(LimbControllerNode):
    def __init__(self, limb: int, after: int, **kwargs) -> None:
        super().__init__(limb=limb, **kwargs)
        self._after = after
        self._seen = 0

    def _on_state(self, data: bytes) -> None:
        self._seen += 1
        if self._seen >= self._after:
            raise ValueError(f'injected fault at sample {self._seen}')
        super()._on_state(data)


def main() -> int:
    limb, after = int(sys.argv[1]), int(sys.argv[2])
    assert intra_process.participant_profile() is not None
    factories = [BridgeNode, TrajectoryNode]
    for i in range(1, 7):
        if i == limb:
            factories.append(partial(FaultyController, limb=i, after=after))
        else:
            factories.append(partial(LimbControllerNode, limb=i))
    return run_nodes(
        factories,
        ['faulty_graph', *sys.argv[3:]],
        on_shutdown=bridge_shutdown,
        intra_process_delivery=True,
        on_node_fault=composed.on_node_fault,
    )


if __name__ == '__main__':
    sys.exit(main())
