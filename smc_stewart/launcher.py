"""Start and stop the node graph as processes (what ``ros2 launch`` does on a full install).

The graph: ``bridge``, ``trajectory`` and six ``limb_controller`` nodes, all on one executor
in one process with intra-process delivery (``composed``, the default: the real-time
deployment, :mod:`smc_stewart.nodes.composed`), or each in its own process
(``composed=False``: ``--separate``; in real time with the rate and gains such processes
hold on two cores, ``--params config/presets/separate_processes.yaml``). Stopping signals
the bridge first, so the drives are in the safe hold before any controller goes away, then
the others; every process is stopped by PID (SIGINT, SIGTERM, SIGKILL after grace periods).
On Linux the children also get SIGTERM if the launching process ends without stopping them
(killed, crashed): they run in sessions of their own, out of reach of a signal to its group.
"""

from __future__ import annotations

import contextlib
import logging
import os
import signal
import subprocess
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from smc_stewart.interfaces import LIMB_NUMBERS

LOG = logging.getLogger(__name__)
STOP_GRACE_S = 5.0  # seconds between SIGINT and SIGTERM
KILL_GRACE_S = 3.0  # seconds between SIGTERM and SIGKILL
PR_SET_PDEATHSIG = 1  # prctl(2) option: the signal this process gets when its parent ends


def _parent_death_signal():
    """A ``preexec_fn`` that asks the kernel for SIGTERM when the launcher ends (Linux only;
    None elsewhere). SIGTERM, not SIGKILL: the bridge still holds the drives and the
    recorder still closes its bag. ``prctl`` is looked up here, before any fork: the child
    of a process with middleware threads must not load libraries.
    """
    if not sys.platform.startswith('linux'):
        return None
    import ctypes

    prctl = ctypes.CDLL(None, use_errno=True).prctl
    parent = os.getpid()

    def arm() -> None:
        prctl(PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0)
        if os.getppid() != parent:  # the launcher ended before the request was made
            os.kill(os.getpid(), signal.SIGTERM)

    return arm


@dataclass
class ProcessSpec:
    """One process of the graph: a name, a module with ``main()``, its ROS arguments."""

    name: str
    module: str
    ros_args: list[str] = field(default_factory=list)
    app_args: list[str] = field(default_factory=list)

    def command(self) -> list[str]:
        cmd = [sys.executable, '-m', self.module, *self.app_args]
        if self.ros_args:
            cmd += ['--ros-args', *self.ros_args]
        return cmd


def recorder_spec(
    params_files: Sequence[str | os.PathLike],
    bag_dir: str | os.PathLike,
    topics: Sequence[str] = (),
) -> ProcessSpec:
    """``smc-stewart record`` into ``bag_dir`` as a process of the graph (``topics`` empty:
    every topic, also those that appear later)."""
    args = [a for f in params_files for a in ('--params-file', str(Path(f).resolve()))]
    args += ['-p', f'output_dir:={bag_dir}']
    if topics:
        args += ['-p', 'topics:=[' + ', '.join(f"'{t}'" for t in topics) + ']']
    return ProcessSpec('recorder', 'smc_stewart.nodes.recorder', args)


def graph_specs(
    params_files: Sequence[str | os.PathLike] = (),
    lockstep: bool = False,
    backend: str | None = None,
    mode: str | None = None,
    composed: bool = True,
    log_level: str | None = None,
    bridge_params: Sequence[str] = (),
    intra_process: bool | None = None,
    record: tuple[str | os.PathLike, Sequence[str]] | None = None,
) -> list[ProcessSpec]:
    """The processes of the whole graph, bridge first.

    ``intra_process`` (composed only): hand messages between the nodes directly (True), send
    them through DDS (False), or leave it to ``SMC_STEWART_INTRA_PROCESS`` (None: on).
    ``record`` (composed only): ``(bag directory, topics)`` for a recorder node in the
    container (topics empty: every topic).
    """
    if intra_process is not None and not composed:
        raise ValueError('intra_process applies to the composed graph only')
    if record is not None and not composed:
        raise ValueError('record applies to the composed graph only')
    common: list[str] = []
    for path in params_files:
        common += ['--params-file', str(Path(path).resolve())]
    if lockstep:
        common += ['-p', 'use_sim_time:=true']
    if log_level:
        common += ['--log-level', log_level]
    bridge = list(common)
    if backend:
        bridge += ['-p', f'backend:={backend}']
    for assignment in bridge_params:
        bridge += ['-p', assignment]
    controller = list(common)
    if mode:
        controller += ['-p', f'mode:={mode}']
    if composed:
        args = list(common)
        if backend:
            args += ['-p', f'backend:={backend}']
        for assignment in bridge_params:
            args += ['-p', assignment]
        if mode:
            args += ['-p', f'mode:={mode}']
        app = [] if intra_process is None else ['--intra-process', 'on' if intra_process else 'off']
        if record is not None:
            bag_dir, topics = record
            app += ['--record', str(Path(bag_dir).resolve())]
            for topic in topics:
                app += ['--record-topic', topic]
        return [ProcessSpec('graph', 'smc_stewart.nodes.composed', args, app)]
    specs = [
        ProcessSpec('bridge', 'smc_stewart.nodes.bridge', bridge),
        ProcessSpec('trajectory', 'smc_stewart.nodes.trajectory', list(common)),
    ]
    for limb in LIMB_NUMBERS:
        specs.append(
            ProcessSpec(
                f'limb_controller_{limb}',
                'smc_stewart.nodes.limb_controller',
                [*controller, '-r', f'__node:=limb_controller_{limb}', '-p', f'limb:={limb}'],
            )
        )
    return specs


class GraphProcesses:
    """The running graph: start, watch, stop (bridge first)."""

    def __init__(self, specs: Sequence[ProcessSpec], log_dir: Path | None = None) -> None:
        self.specs = list(specs)
        self.log_dir = log_dir
        self.procs: dict[str, subprocess.Popen] = {}
        self._logs: list = []

    def start(self) -> None:
        preexec = _parent_death_signal()
        for spec in self.specs:
            if self.log_dir is not None:
                self.log_dir.mkdir(parents=True, exist_ok=True)
                out = open(self.log_dir / f'{spec.name}.log', 'wb')  # noqa: SIM115 (closed in stop)
                self._logs.append(out)
                stdout, stderr = out, subprocess.STDOUT
            else:
                stdout, stderr = None, None
            self.procs[spec.name] = subprocess.Popen(
                spec.command(),
                stdout=stdout,
                stderr=stderr,
                stdin=subprocess.DEVNULL,
                start_new_session=True,  # Ctrl-C reaches us only; we stop them in order
                preexec_fn=preexec,  # no library loads in the child: _parent_death_signal
            )
            LOG.info('started %s (pid %d)', spec.name, self.procs[spec.name].pid)

    def exited(self) -> dict[str, int]:
        """Processes that have ended, with their exit codes."""
        return {n: p.returncode for n, p in self.procs.items() if p.poll() is not None}

    def pids(self) -> dict[str, int]:
        return {name: proc.pid for name, proc in self.procs.items()}

    def stop(self) -> dict[str, int]:
        """Bridge (or the composed graph) first, then the rest; returns the exit codes."""
        order = sorted(self.procs, key=lambda n: 0 if n in ('bridge', 'graph') else 1)
        first, rest = order[:1], order[1:]
        for group in (first, rest):
            procs = [self.procs[n] for n in group]
            for sig, grace in (
                (signal.SIGINT, STOP_GRACE_S),
                (signal.SIGTERM, KILL_GRACE_S),
                (signal.SIGKILL, KILL_GRACE_S),
            ):
                alive = [p for p in procs if p.poll() is None]
                if not alive:
                    break
                for p in alive:
                    p.send_signal(sig)
                deadline = time.monotonic() + grace
                for p in alive:
                    with contextlib.suppress(subprocess.TimeoutExpired):
                        p.wait(max(0.0, deadline - time.monotonic()))
        for proc in self.procs.values():
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(proc.pid, signal.SIGKILL)  # sweep anything the child left behind
            proc.wait()
        for log in self._logs:
            log.close()
        return {n: p.returncode for n, p in self.procs.items()}
