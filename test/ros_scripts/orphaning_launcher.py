"""Starts two harmless children with the launcher's GraphProcesses, prints their PIDs, then
waits to be killed (the test SIGKILLs it: no chance to stop them)."""

import json
import sys
import time

from smc_stewart.launcher import GraphProcesses, ProcessSpec

SLEEP = ['-n', '1', '-r', '1', 'import time; time.sleep(600)']
graph = GraphProcesses([ProcessSpec(f'sleeper_{i}', 'timeit', app_args=SLEEP) for i in (1, 2)])
graph.start()
print(json.dumps(graph.pids()), flush=True)
time.sleep(600)
sys.exit(0)
