"""A node process in the shape of the real ones (nodes.common.run_nodes) whose on_shutdown
takes ``argv[1]`` seconds, like a bridge putting real drives in a safe hold; with
``hang-teardown`` as ``argv[2]``, destroying the node never returns (as when the middleware
deadlocks there).

Prints ``spinning`` once the spin runs, ``cleanup started`` / ``cleanup done`` around the
on_shutdown (and logs ``cleanup logged`` through the node's logger, as the bridge logs its
safe hold there); the test sends signals in between.
"""

import sys
import time

from smc_stewart.nodes.common import GraphNode, run_nodes

CLEANUP_S = float(sys.argv[1])
HANG_TEARDOWN = sys.argv[2:] == ['hang-teardown']


class Ticking(GraphNode):
    def __init__(self):
        super().__init__('slow_shutdown_node')
        self._said = False
        self.create_timer(0.001, self._tick)

    def destroy_node(self):
        if HANG_TEARDOWN:
            print('teardown hangs', flush=True)
            time.sleep(3600)
        super().destroy_node()

    def _tick(self):
        if not self._said:
            print('spinning', flush=True)
            self._said = True


def _cleanup(nodes):
    print('cleanup started', flush=True)
    nodes[0].get_logger().info('cleanup logged')
    time.sleep(CLEANUP_S)
    print('cleanup done', flush=True)


sys.exit(run_nodes([Ticking], sys.argv[:1], on_shutdown=_cleanup))
