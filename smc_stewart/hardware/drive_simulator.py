"""Simulated CANopen drives: the dual-stage limb plants behind real CANopen slave nodes.

Per limb a CiA 402 drive (``canopen.LocalNode`` built from the shipped
``eds/smc_drive402.eds``) and, per I/O node of ``canopen.io.node_ids``, a CiA 401 analogue
I/O module (``eds/smc_io401.eds``); behind them one vectorised
:class:`~smc_stewart.core.dual_stage_limb.DualStageLimbPlant` of six limbs (thesis
(5.3)-(5.6)). The master configures the nodes over SDO (PDO mapping, mode of operation
0x6060, rated current 0x6075, heartbeat 0x1017) and the simulator adopts what was written
when a node enters OPERATIONAL, as a real device does.

Timing (one sample of transport delay, lockstep-reproducible): at SYNC k every drive
applies the RPDO received before SYNC k (controlword through the CiA 402 state machine,
target torque as motor current when OPERATION ENABLED in cyclic synchronous torque mode;
the I/O module its analogue outputs as piezo voltages), the plant advances one period with
those outputs (not before the first SYNC), and the encoder and tip sensors are sampled into
the TPDOs of SYNC k. So a run through the simulator takes the same plant steps, with the
same noise draws, as the ``sim`` back-end: the differences are the PDO quantisation only.

Fault injection (:meth:`DriveSimulator.inject_fault`): a drive FAULT with its EMCY, a
silent heartbeat, lost TPDOs, bus-off and error-passive error frames.

Known limitations: no SDO block transfer, no LSS, no node guarding; the error frames are
the SocketCAN encoding (what python-can's ``socketcan`` interface reports); a node reset by
NMT keeps its configuration (a real one would reload it from its non-volatile memory).

Run standalone across processes (host-local multicast, TTL 0), with the same parameter
file as the bridge: the bus (interface, channel, UDP port) is read from it as the bridge
reads it (:func:`simulator_params`)::

    python -m smc_stewart.hardware.drive_simulator \
        --params config/presets/canopen_external_simulator.yaml
    smc-stewart launch --lockstep --params config/presets/canopen_external_simulator.yaml
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from smc_stewart.core.dual_stage_limb import DualStageLimbPlant
from smc_stewart.hardware import cia402
from smc_stewart.hardware.canopen_layout import (
    ANALOGUE_INPUT_32,
    ANALOGUE_OUTPUT_32,
    BRIDGE_NODE,
    CONTROLWORD,
    CYCLIC_SYNCHRONOUS_TORQUE,
    ERROR_CODE,
    MAX_TORQUE,
    MODES_OF_OPERATION,
    MODES_OF_OPERATION_DISPLAY,
    MOTOR_RATED_CURRENT,
    N_LIMBS,
    POSITION_ACTUAL,
    STATUSWORD,
    SYNC_COB_ID,
    TARGET_TORQUE,
    CanopenLayout,
    bus_origin,
    drive_eds_path,
    io_eds_path,
    make_network,
)

__all__ = ['DriveSimulator', 'FAULT_KINDS', 'main', 'simulator_params']

LOG = logging.getLogger(__name__)

NMT_COB_ID = 0x000
NMT_OPERATIONAL = 5
EMCY_OVERCURRENT = 0x2310  # CiA 301 error code: continuous over-current (device output side)
ERROR_REGISTER_CURRENT = 0x03  # generic + current bits of 0x1001
# SocketCAN error-frame encoding (linux/can/error.h).
CAN_ERR_CRTL = 0x004
CAN_ERR_BUSOFF = 0x040
CAN_ERR_RESTARTED = 0x100
CAN_ERR_CRTL_RX_PASSIVE = 0x10
CAN_ERR_CRTL_TX_PASSIVE = 0x20
CAN_ERR_CRTL_ACTIVE = 0x40

FAULT_KINDS = ('drive_fault', 'heartbeat', 'lost_pdo', 'bus_off', 'error_passive')


class _Drive:
    """Device-side state of one CiA 402 drive."""

    def __init__(self, node) -> None:
        self.node = node
        self.state = cia402.NOT_READY
        self.last_controlword = 0
        self.mode = 0
        self.amps_per_unit = 0.0
        self.max_units = 32767
        self.fault_code = 0  # injected fault to raise at the next SYNC (0: none)
        self.fault_persistent = False
        self.error_code = 0
        self.configured = False


class DriveSimulator:
    """Six simulated dual-stage limbs on a CAN bus, as CANopen slave nodes.

    Parameters
    ----------
    params : mapping
        Flattened parameters: ``config/canopen.yaml`` (bus, node IDs, scaling),
        ``config/limb.yaml`` (the plant) and ``rate_hz``.
    seed : int
        Seed of the plant's tip-sensor noise (the ``sim`` back-end's ``sim.seed``).
    absent : iterable of int
        Node IDs not to create (a drive that does not answer).
    bus_origin : mapping, optional
        Where the bus keys came from (:func:`simulator_params`), for the messages about the
        bus; None: compared with the defaults only.
    """

    def __init__(
        self,
        params: Mapping[str, Any],
        seed: int = 0,
        absent=(),
        bus_origin: Mapping[str, str] | None = None,
    ) -> None:
        import canopen

        self.layout = layout = CanopenLayout(params, bus_origin)
        self.plant = DualStageLimbPlant.from_params(params, n_limbs=N_LIMBS, seed=seed)
        self._lock = threading.RLock()
        self.network = make_network(layout)
        absent = {int(a) for a in absent}
        self.drives: dict[int, _Drive] = {}
        self.ios: dict[int, Any] = {}
        for node_id in layout.drive_ids.tolist():
            if node_id not in absent:
                node = canopen.LocalNode(node_id, str(drive_eds_path()))
                self.network.add_node(node)
                self.drives[node_id] = _Drive(node)
        for node_id in sorted(set(layout.io_ids.tolist())):
            if node_id not in absent:
                node = canopen.LocalNode(node_id, str(io_eds_path()))
                self.network.add_node(node)
                self.ios[node_id] = node
        self._io_configured: set[int] = set()
        self._current_a = np.zeros(N_LIMBS)
        self._voltage_v = np.zeros(N_LIMBS)
        self._synced = False
        self.sync_count = 0
        self._drop_tpdo: set[int] = set()
        self._silent: set[int] = set()
        # Boot: INITIALISING (boot-up message) -> PRE-OPERATIONAL, and the drives' own
        # automatic transition 1 (NOT READY TO SWITCH ON -> SWITCH ON DISABLED).
        for node in self._all_nodes():
            node.nmt.send_command(0x81)
            node.nmt.send_command(0x80)
        for drive in self.drives.values():
            drive.state = cia402.SWITCH_ON_DISABLED
        self.network.subscribe(SYNC_COB_ID, self._on_sync)
        self.network.subscribe(NMT_COB_ID, self._on_nmt)

    def _all_nodes(self):
        return [*(d.node for d in self.drives.values()), *self.ios.values()]

    # ---- configuration written by the master ---------------------------------------------

    def _on_nmt(self, can_id, data, timestamp) -> None:
        """After the node's own NMT handling: adopt the configuration on OPERATIONAL."""
        with self._lock:
            for drive in self.drives.values():
                operational = drive.node.nmt.state == 'OPERATIONAL'
                if operational and not drive.configured:
                    self._configure_drive(drive)
                drive.configured = operational
            for node_id, node in self.ios.items():
                operational = node.nmt.state == 'OPERATIONAL'
                if operational and node_id not in self._io_configured:
                    node.rpdo.read(from_od=False)
                    node.tpdo.read(from_od=False)
                    self._io_configured.add(node_id)
                elif not operational:
                    self._io_configured.discard(node_id)

    def _configure_drive(self, drive: _Drive) -> None:
        node = drive.node
        node.rpdo.read(from_od=False)  # the mapping the master wrote (or the EDS default)
        node.tpdo.read(from_od=False)
        drive.mode = int(node.sdo[MODES_OF_OPERATION].raw)
        rated_ma = int(node.sdo[MOTOR_RATED_CURRENT].raw)
        drive.amps_per_unit = rated_ma / 1000.0 / 1000.0
        drive.max_units = int(node.sdo[MAX_TORQUE].raw)

    # ---- the cycle ------------------------------------------------------------------------

    def _on_sync(self, can_id, data, timestamp) -> None:
        with self._lock:
            self._cycle()

    def _cycle(self) -> None:
        layout = self.layout
        current = np.zeros(N_LIMBS)
        for limb, node_id in enumerate(layout.drive_ids.tolist()):
            drive = self.drives.get(node_id)
            if drive is None or not drive.configured:
                continue
            rx = _values(drive.node.rpdo)
            self._drive_state(drive, int(rx.get(CONTROLWORD, 0)))
            enabled = (
                drive.state == cia402.OPERATION_ENABLED and drive.mode == CYCLIC_SYNCHRONOUS_TORQUE
            )
            if enabled:
                units = np.clip(int(rx.get(TARGET_TORQUE, 0)), -drive.max_units, drive.max_units)
                current[limb] = units * drive.amps_per_unit
        self._current_a = current
        for node_id, node in self.ios.items():
            if node_id not in self._io_configured:
                continue
            for pdo in node.rpdo.map.values():
                if not pdo.enabled:
                    continue
                for var in pdo.map:
                    if var.index == ANALOGUE_OUTPUT_32:
                        limb = self._io_limb(node_id, var.subindex)
                        if limb is not None:
                            self._voltage_v[limb] = var.raw * layout.volts_per_count
        if self._synced:
            self.plant.step(self._current_a, self._voltage_v)
        self._synced = True
        self.sync_count += 1
        macro, tip = self.plant.measure()
        positions = layout.position_to_counts(macro)
        tips = layout.tip_to_counts(tip)
        for limb, node_id in enumerate(layout.drive_ids.tolist()):
            drive = self.drives.get(node_id)
            if drive is None or not drive.configured or node_id in self._drop_tpdo:
                continue
            values = {
                STATUSWORD: cia402.statusword_of(drive.state),
                POSITION_ACTUAL: int(positions[limb]),
                MODES_OF_OPERATION_DISPLAY: drive.mode,
                ERROR_CODE: drive.error_code,
                0x6077: int(round(current[limb] / drive.amps_per_unit))
                if drive.amps_per_unit
                else 0,
            }
            _transmit(drive.node.tpdo, values)
        for node_id, node in self.ios.items():
            if node_id not in self._io_configured or node_id in self._drop_tpdo:
                continue
            for pdo in node.tpdo.map.values():
                if not pdo.enabled:
                    continue
                for var in pdo.map:
                    if var.index == ANALOGUE_INPUT_32:
                        limb = self._io_limb(node_id, var.subindex)
                        var.raw = int(tips[limb]) if limb is not None else 0
                pdo.transmit()

    def _io_limb(self, node_id: int, channel: int) -> int | None:
        layout = self.layout
        hits = np.flatnonzero((layout.io_ids == node_id) & (layout.io_channel == channel))
        return int(hits[0]) if hits.size else None

    def _drive_state(self, drive: _Drive, controlword: int) -> None:
        """One step of the device-side CiA 402 state machine at this SYNC."""
        if drive.fault_code and drive.state not in (cia402.FAULT, cia402.FAULT_REACTION_ACTIVE):
            drive.state = cia402.FAULT_REACTION_ACTIVE  # transition 13
            drive.error_code = drive.fault_code
            drive.node.emcy.send(drive.fault_code, ERROR_REGISTER_CURRENT)
        elif drive.state == cia402.FAULT_REACTION_ACTIVE:
            drive.state = cia402.FAULT  # transition 14 (automatic)
        else:
            new, number = cia402.drive_transition(drive.state, controlword, drive.last_controlword)
            if number == 15:
                if drive.fault_persistent:
                    new = cia402.FAULT
                else:
                    drive.fault_code = 0
                    drive.error_code = 0
                    drive.node.emcy.reset()
            drive.state = new
        drive.last_controlword = controlword

    # ---- fault injection ------------------------------------------------------------------

    def inject_fault(self, kind: str, node_id: int | None = None, persistent: bool = False):
        """Make a node (or the bus) misbehave from the next SYNC on.

        ``drive_fault``: the drive goes to FAULT (REACTION ACTIVE, then FAULT) with EMCY
        0x2310; a fault reset (transition 15) clears it unless ``persistent``.
        ``heartbeat``: the node stops its heartbeat (PDOs go on). ``lost_pdo``: its TPDOs
        are no longer sent. ``bus_off`` / ``error_passive``: a SocketCAN error frame.
        """
        import can

        if kind not in FAULT_KINDS:
            raise ValueError(f'fault kind {kind!r}: must be one of {list(FAULT_KINDS)}')
        with self._lock:
            if kind == 'drive_fault':
                self.drives[node_id].fault_code = EMCY_OVERCURRENT
                self.drives[node_id].fault_persistent = persistent
            elif kind == 'heartbeat':
                self._node(node_id).nmt.stop_heartbeat()
                self._silent.add(node_id)
            elif kind == 'lost_pdo':
                self._drop_tpdo.add(node_id)
            else:
                if kind == 'bus_off':
                    frame = can.Message(arbitration_id=CAN_ERR_BUSOFF, is_error_frame=True)
                else:
                    data = bytes([0, CAN_ERR_CRTL_RX_PASSIVE | CAN_ERR_CRTL_TX_PASSIVE, 0, 0])
                    frame = can.Message(
                        arbitration_id=CAN_ERR_CRTL, data=data + bytes(4), is_error_frame=True
                    )
                self.network.bus.send(frame)

    def clear_faults(self) -> None:
        """Undo every injected fault (the drive fault itself still needs a fault reset)."""
        import can

        with self._lock:
            for drive in self.drives.values():
                drive.fault_persistent = False
            for node_id in self._silent:
                node = self._node(node_id)
                node.nmt.start_heartbeat(int(node.sdo[0x1017].raw))
            self._silent.clear()
            self._drop_tpdo.clear()
            self.network.bus.send(
                can.Message(arbitration_id=CAN_ERR_RESTARTED, is_error_frame=True)
            )

    def _node(self, node_id: int):
        if node_id in self.drives:
            return self.drives[node_id].node
        return self.ios[node_id]

    def drive_state(self, node_id: int) -> str:
        """The CiA 402 state of a drive (device side)."""
        return self.drives[node_id].state

    def close(self) -> None:
        for node in self._all_nodes():
            node.nmt.stop_heartbeat()
        self.network.disconnect()


def _values(pdo_base) -> dict[int, int]:
    """Decoded values of every enabled RPDO of a node, by object index."""
    out: dict[int, int] = {}
    for pdo in pdo_base.map.values():
        if pdo.enabled:
            for var in pdo.map:
                out[var.index] = var.raw
    return out


def _transmit(pdo_base, values: Mapping[int, int]) -> None:
    for pdo in pdo_base.map.values():
        if not pdo.enabled:
            continue
        for var in pdo.map:
            var.raw = values.get(var.index, 0)
        pdo.transmit()


def _parse_args(argv):
    import argparse

    p = argparse.ArgumentParser(
        prog='python -m smc_stewart.hardware.drive_simulator',
        description='Simulated CiA 402 drives and CiA 401 I/O for the six limbs on a CAN bus '
        '(python-can); the bridge with backend:=canopen and '
        'canopen.simulator.in_process:=false talks to it.',
    )
    p.add_argument(
        '--params', action='append', default=[], metavar='FILE',
        help='ROS 2 parameter file over the defaults (repeatable), read as the bridge reads '
        'it: give both the same files, e.g. config/presets/canopen_external_simulator.yaml',
    )  # fmt: skip
    p.add_argument(
        '--interface', help='python-can interface (default: canopen.bus.interface of --params)'
    )
    p.add_argument(
        '--channel',
        help='channel, for udp_multicast a multicast group (default: canopen.bus.channel of '
        '--params)',
    )
    p.add_argument('--seed', type=int, help='tip-sensor noise seed (default: sim.seed)')
    p.add_argument(
        '--control', metavar='PATH',
        help='read fault injections, one per line, from PATH (a named pipe, or - for stdin): '
        f'"fault KIND [NODE] [persistent]" (KIND: {", ".join(FAULT_KINDS)}) or "clear"',
    )  # fmt: skip
    return p.parse_args(argv)


def simulator_params(
    params_files: Sequence[str] = (), interface: str | None = None, channel: str | None = None
) -> tuple[dict[str, Any], dict[str, str]]:
    """The simulator's parameters and where its bus came from.

    Read as the bridge reads them: its default files (``NODE_DEFAULT_FILES["bridge"]``),
    then each file of ``params_files`` in order (its ``/**`` and ``bridge`` sections), so the
    same files give both the same bus. ``interface`` / ``channel`` (``--interface`` /
    ``--channel``) replace the file's values and nothing else: a udp_multicast interface
    whose channel is not a multicast group is refused by the layout, naming where each came
    from. Returns ``(params, bus_origin)``
    (:func:`~smc_stewart.hardware.canopen_layout.bus_origin`).
    """
    from smc_stewart.core.parameter_check import NODE_DEFAULT_FILES
    from smc_stewart.core.params import load_params

    params = load_params(NODE_DEFAULT_FILES[BRIDGE_NODE], params_files, node_name=BRIDGE_NODE)
    options = {}
    if interface:
        params['canopen.bus.interface'] = interface
        options['canopen.bus.interface'] = 'option --interface'
    if channel:
        params['canopen.bus.channel'] = channel
        options['canopen.bus.channel'] = 'option --channel'
    params['canopen.simulator.in_process'] = False  # this process is the simulator
    return params, bus_origin(params, params_files, options)


def _control_loop(sim: DriveSimulator, path: str) -> None:
    """Fault injection from text lines: ``fault KIND [NODE] [persistent]`` or ``clear``.

    ``path`` is ``-`` (stdin), a file (read once) or a named pipe (reopened for each writer).
    """
    import os
    import stat
    import sys

    if path == '-':
        _control_lines(sim, sys.stdin)
        return
    while True:
        with open(path) as stream:
            _control_lines(sim, stream)
        if not stat.S_ISFIFO(os.stat(path).st_mode):
            return  # a plain file is read once; a named pipe again for its next writer


def _control_lines(sim: DriveSimulator, stream) -> None:
    for line in stream:
        words = line.split()
        try:
            if words[:1] == ['fault'] and len(words) >= 2:
                node = int(words[2]) if len(words) > 2 else None
                sim.inject_fault(words[1], node, persistent='persistent' in words[3:])
            elif words == ['clear']:
                sim.clear_faults()
            elif words:
                raise ValueError('expected: fault KIND [NODE] [persistent] | clear')
        except (ValueError, KeyError) as exc:
            LOG.error('control %r: %s', line.strip(), exc)
            continue
        LOG.info('control: %s', line.strip())


def main(argv=None) -> int:
    """Run the simulator until Ctrl-C / SIGTERM."""
    import signal
    import sys

    from smc_stewart.core.params import ConfigError, require_int

    args = _parse_args(argv)
    logging.basicConfig(level=logging.INFO, stream=sys.stderr, format='%(message)s')
    logging.getLogger('canopen').setLevel(logging.WARNING)  # its INFO is per-object chatter
    try:
        params, origin = simulator_params(args.params, args.interface, args.channel)
        seed = args.seed if args.seed is not None else require_int(params, 'sim.seed', 0)
        sim = DriveSimulator(params, seed=seed, bus_origin=origin)
    except ConfigError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2
    layout = sim.layout
    LOG.info(
        'drive simulator on %s: drives %s, I/O %s',
        layout.describe_bus(),
        layout.drive_ids.tolist(),
        sorted(set(layout.io_ids.tolist())),
    )
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    if args.control:
        threading.Thread(target=_control_loop, args=(sim, args.control), daemon=True).start()
    try:
        while not stop.wait(0.5):
            pass
    except KeyboardInterrupt:
        pass
    finally:
        sim.close()
    LOG.info('drive simulator stopped after %d SYNCs', sim.sync_count)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
