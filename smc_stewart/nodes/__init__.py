"""Thin rclpy shells around core objects: parameters, topics and timing.

Importing this package (every node executable does, before numpy) limits OpenBLAS to one
thread unless ``OPENBLAS_NUM_THREADS`` is already set: the nodes' linear algebra is 2x2 to
6x6 per tick, where a BLAS thread pool only competes with the graph's other processes for
the cores.
"""

import os

os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')
