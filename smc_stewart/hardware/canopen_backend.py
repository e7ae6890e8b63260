"""The ``canopen`` back-end: six dual-stage limbs behind CiA 402 drives and CiA 401 I/O.

Per limb a CiA 402 drive runs the ball-screw motor in cyclic synchronous torque mode
(0x6060 = 10; target torque 0x6071 is the motor current, position actual 0x6064 the
encoder), and a channel of a CiA 401 analogue I/O module drives the piezo amplifier
(0x6412) and reads the tip sensor (0x6402). Node IDs, PDO map, scaling, bus and timeouts:
``config/canopen.yaml`` (:class:`~smc_stewart.hardware.canopen_layout.CanopenLayout`,
which also refuses a rate over the bus capacity).

Start-up (blocking, in the constructor): every node must answer an SDO read of its device
type (0x1000) or start fails naming the node ID, before anything moves; then the heartbeat
(0x1017), the mode of operation, rated current and max torque, and the PDO mapping are
written over SDO, each node's first heartbeat is awaited, NMT starts the nodes, and the
first SYNC samples the sensors.

Cycle (the bridge's tick, :class:`~smc_stewart.hardware.backend.Backend`): ``advance()``
sends SYNC and waits (bounded) for every TPDO of it; ``read()`` returns their positions;
``apply()`` sends the RPDOs (controlword and target torque per drive, analogue outputs per
I/O module) that the drives apply at the next SYNC. With ``canopen.sync.producer: timer``
canopen's SYNC producer runs at ``rate_hz`` instead and ``advance()`` waits for the next
complete set of TPDOs: the same code path for real-time hardware.

CiA 402 (:mod:`smc_stewart.hardware.cia402`): each tick the controlword makes at most one
transition towards OPERATION ENABLED (shutdown 2, switch on 3, enable operation 4, fault
reset 15 while held); never a blocking wait.

Faults (:meth:`check_faults`, the bridge then holds all limbs, latched): a drive in FAULT
(with its EMCY code), a node whose heartbeat is older than the consumer timeout or reports
an NMT state other than OPERATIONAL, a TPDO missing after a SYNC, a bus-off or
error-passive error frame, a drive not enabled within ``timeouts.enable_s``. The reason
names the node and the cause. Recovery: while held, faulted drives get a fault reset and
stopped nodes an NMT start (``recovery.fault_reset_in_hold``); once the cause is gone
``check_faults`` is empty again, and motion resumes only on the explicit ``/bridge/enable``.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Mapping
from typing import Any

import can
import numpy as np

from smc_stewart.core.geometry import PlatformGeometry
from smc_stewart.core.params import ConfigError, require_int
from smc_stewart.hardware import cia402
from smc_stewart.hardware.backend import Backend, BackendFault
from smc_stewart.hardware.canopen_layout import (
    ANALOGUE_INPUT_32,
    ANALOGUE_OUTPUT_32,
    CONTROLWORD,
    CYCLIC_SYNCHRONOUS_TORQUE,
    DEVICE_TYPE,
    MAX_TORQUE,
    MODES_OF_OPERATION,
    MOTOR_RATED_CURRENT,
    N_LIMBS,
    POSITION_ACTUAL,
    PRODUCER_HEARTBEAT,
    RPDO_COB_BASE,
    STATUSWORD,
    TARGET_TORQUE,
    TPDO_COB_BASE,
    CanopenLayout,
    drive_eds_path,
    io_eds_path,
    make_network,
    with_canopen_defaults,
)

__all__ = ['CanopenBackend', 'CanopenStartError']

LOG = logging.getLogger(__name__)

PROFILE_DRIVE = 402  # low word of 0x1000
PROFILE_IO = 401
NMT_OPERATIONAL = 5
NMT_STATE_NAMES = {0: 'BOOT-UP', 4: 'STOPPED', 5: 'OPERATIONAL', 127: 'PRE-OPERATIONAL'}
# SocketCAN error-frame encoding (linux/can/error.h), as python-can reports it.
CAN_ERR_CRTL = 0x004
CAN_ERR_BUSOFF = 0x040
CAN_ERR_RESTARTED = 0x100
CAN_ERR_CRTL_PASSIVE = 0x30  # RX | TX passive
CAN_ERR_CRTL_ACTIVE = 0x40
NMT_RESTART_INTERVAL_S = 0.2  # seconds between NMT start attempts for a stopped node


class CanopenStartError(BackendFault, ConfigError):
    """A node does not answer (or is the wrong device) at start: no motion.

    Also a :class:`ConfigError`, so the node ``main()`` prints the one-line reason.
    """


class _BusErrorListener(can.Listener):
    """python-can listener for error frames (bus-off, error passive, restarted)."""

    def __init__(self) -> None:
        super().__init__()
        self.condition = ''
        self.events = 0

    def on_message_received(self, msg) -> None:
        if not msg.is_error_frame:
            return
        self.events += 1
        cls = msg.arbitration_id
        if cls & CAN_ERR_BUSOFF:
            self.condition = 'bus-off'
        elif cls & CAN_ERR_CRTL and len(msg.data) > 1 and msg.data[1] & CAN_ERR_CRTL_PASSIVE:
            self.condition = 'error passive'
        elif cls & CAN_ERR_RESTARTED or (
            cls & CAN_ERR_CRTL and len(msg.data) > 1 and msg.data[1] & CAN_ERR_CRTL_ACTIVE
        ):
            self.condition = ''

    def on_error(self, exc: Exception) -> None:
        self.condition = f'bus error ({exc})'

    def stop(self) -> None:
        pass


class CanopenBackend(Backend):
    """The bridge back-end for CANopen drives (``backend: canopen``).

    Parameters
    ----------
    params : mapping
        Flattened parameters; ``config/canopen.yaml`` defaults are filled in under them.
        With ``canopen.simulator.in_process`` a
        :class:`~smc_stewart.hardware.drive_simulator.DriveSimulator` is started on the
        virtual bus (seed ``sim.seed``).
    geometry : PlatformGeometry
        Not used by the drives (kept for the common back-end signature).
    simulator_absent : iterable of int
        Node IDs the in-process simulator leaves out (tests: a drive that does not answer).
    bus_origin : mapping, optional
        Where the bus keys came from (:func:`~smc_stewart.hardware.canopen_layout.bus_origin`),
        for the messages about the bus; None: compared with the defaults only.

    Raises
    ------
    ConfigError
        A bad configuration (overlapping node IDs, unknown interface, rate over capacity).
    CanopenStartError
        A node that does not answer at start, or is not the expected device.
    """

    def __init__(
        self,
        params: Mapping[str, Any],
        geometry: PlatformGeometry | None = None,
        simulator_absent=(),
        bus_origin: Mapping[str, str] | None = None,
    ) -> None:
        params = with_canopen_defaults(params)
        self.layout = layout = CanopenLayout(params, bus_origin)
        self.geometry = geometry
        self.simulator = None
        self.network = None
        self.n_ticks_enable = max(1, int(round(layout.enable_timeout_s * layout.rate_hz)))
        self._lock = threading.Lock()
        self._cycle_done = threading.Event()
        self._expected: set[int] = set()
        self._received: set[int] = set()
        self._sync_count = 0
        self._statusword = np.zeros(N_LIMBS, dtype=int)
        self._state = [cia402.NOT_READY] * N_LIMBS
        self._controlword = np.zeros(N_LIMBS, dtype=int)
        self._not_enabled_ticks = np.zeros(N_LIMBS, dtype=int)
        self._recovering = np.zeros(N_LIMBS, dtype=bool)  # faulted, not yet re-enabled
        self._fault_cause = [''] * N_LIMBS  # the EMCY of the fault being recovered from
        self._macro_m = np.zeros(N_LIMBS)
        self._tip_m = np.zeros(N_LIMBS)
        self._cmd_current = np.zeros(N_LIMBS)
        self._cmd_voltage = np.zeros(N_LIMBS)
        self._applied_current = np.zeros(N_LIMBS)
        self._holding = False
        self._lost: dict[int, str] = {}
        self._lost_total = 0
        self._emcy: dict[int, str] = {}
        self._heartbeat_mono: dict[int, float] = {}
        self._heartbeat_state: dict[int, int] = {}
        self._nmt_restart_mono: dict[int, float] = {}
        self._bus_errors = _BusErrorListener()
        try:
            if layout.simulator_in_process:
                from smc_stewart.hardware.drive_simulator import DriveSimulator

                seed = require_int(params, 'sim.seed', 0, min_value=0)
                self.simulator = DriveSimulator(
                    params, seed=seed, absent=simulator_absent, bus_origin=bus_origin
                )
            self._start()
        except BaseException:
            self.close()
            raise

    # ---- start-up -------------------------------------------------------------------------

    def _start(self) -> None:
        import canopen

        layout = self.layout
        self.network = network = make_network(layout)
        network.notifier.add_listener(self._bus_errors)
        self.drives = []
        for node_id in layout.drive_ids.tolist():
            node = canopen.RemoteNode(node_id, str(drive_eds_path()))
            network.add_node(node)
            self.drives.append(node)
        self.ios = {}
        for node_id in sorted(set(layout.io_ids.tolist())):
            node = canopen.RemoteNode(node_id, str(io_eds_path()))
            network.add_node(node)
            self.ios[node_id] = node
        nodes = [*self.drives, *self.ios.values()]
        for node in nodes:
            node.sdo.RESPONSE_TIMEOUT = layout.sdo_timeout_s
            node.sdo.MAX_RETRIES = 1  # one attempt (canopen counts the first try)
            node.nmt.add_heartbeat_callback(
                lambda state, node_id=node.id: self._on_heartbeat(node_id, state)
            )
            node.emcy.add_callback(lambda err, node_id=node.id: self._on_emcy(node_id, err))
        for node in nodes:
            self._identify(node)
        for node in self.drives:
            self._sdo_write(node, PRODUCER_HEARTBEAT, self._heartbeat_ms())
            self._sdo_write(node, MODES_OF_OPERATION, CYCLIC_SYNCHRONOUS_TORQUE)
            self._sdo_write(node, MOTOR_RATED_CURRENT, layout.rated_current_ma)
            self._sdo_write(node, MAX_TORQUE, layout.max_torque_permille)
            self._map_drive(node)
        for node_id, node in self.ios.items():
            self._sdo_write(node, PRODUCER_HEARTBEAT, self._heartbeat_ms())
            self._map_io(node_id, node)
        deadline = time.monotonic() + layout.boot_timeout_s
        for node in nodes:
            while node.id not in self._heartbeat_mono:
                if time.monotonic() > deadline:
                    raise CanopenStartError(
                        f'{layout.describe_node(node.id)}: no heartbeat within '
                        f"{layout.boot_timeout_s:g} s ('canopen.timeouts.boot_s') after "
                        f'setting 0x1017 = {self._heartbeat_ms()} ms; no motion'
                    )
                time.sleep(0.001)
        for node in nodes:
            node.nmt.state = 'OPERATIONAL'
        deadline = time.monotonic() + layout.boot_timeout_s
        for node in nodes:  # the heartbeat confirms the NMT start
            while self._heartbeat_state.get(node.id) != NMT_OPERATIONAL:
                if time.monotonic() > deadline:
                    state = self._heartbeat_state.get(node.id)
                    raise CanopenStartError(
                        f'{layout.describe_node(node.id)}: still in NMT state '
                        f'{NMT_STATE_NAMES.get(state, state)} {layout.boot_timeout_s:g} s '
                        "after NMT start ('canopen.timeouts.boot_s'); no motion"
                    )
                time.sleep(0.001)
        for limb, node in enumerate(self.drives):
            node.tpdo[1].add_callback(lambda pdo, limb=limb: self._on_drive_tpdo(limb, pdo))
        for node_id, node in self.ios.items():
            for pdo in node.tpdo.map.values():
                if pdo.enabled:
                    pdo.add_callback(lambda p, node_id=node_id: self._on_io_tpdo(node_id, p))
        self._expected = {n.tpdo[1].cob_id for n in self.drives} | {
            pdo.cob_id for pdo in layout.io_tx
        }
        if layout.sync_producer == 'timer':
            network.sync.start(1.0 / layout.rate_hz)
        self._exchange()  # SYNC 0: the sensors at rest, read() of tick 0
        LOG.info(
            'CANopen up on %s: drives %s, I/O %s; %d frames/cycle, %.0f %% bus load at '
            '%g Hz (max %.0f Hz)',
            layout.describe_bus(),
            layout.drive_ids.tolist(),
            sorted(self.ios),
            layout.load.frames,
            100 * layout.load.utilisation(layout.rate_hz),
            layout.rate_hz,
            layout.load.max_rate_hz,
        )

    def _heartbeat_ms(self) -> int:
        return max(1, int(round(self.layout.heartbeat_period_s * 1000)))

    def _identify(self, node) -> None:
        from canopen.sdo.exceptions import SdoAbortedError, SdoCommunicationError

        layout = self.layout
        expected = PROFILE_DRIVE if node.id in layout.drive_ids else PROFILE_IO
        try:
            device_type = int(node.sdo[DEVICE_TYPE].raw)
        except SdoCommunicationError as exc:
            raise CanopenStartError(
                f'{layout.describe_node(node.id)} does not answer: SDO read of device type '
                f'0x1000 failed ({exc}) within {layout.sdo_timeout_s:g} s '
                f"('canopen.timeouts.sdo_s') on {layout.describe_bus()}; no motion"
                + (
                    ' (is the drive simulator running, started with the same parameter file?)'
                    if layout.interface == 'udp_multicast'
                    else ''
                )
            ) from exc
        except SdoAbortedError as exc:
            raise CanopenStartError(
                f'{layout.describe_node(node.id)}: SDO read of 0x1000 aborted ({exc})'
            ) from exc
        if device_type & 0xFFFF != expected:
            raise CanopenStartError(
                f'{layout.describe_node(node.id)}: device type 0x{device_type:08X} is not a '
                f'CiA {expected} device; check the node IDs in config/canopen.yaml'
            )

    def _sdo_write(self, node, index: int, value: int, subindex: int | None = None) -> None:
        from canopen.sdo.exceptions import SdoAbortedError, SdoCommunicationError

        if not self.layout.configure_via_sdo:
            return
        try:
            target = node.sdo[index] if subindex is None else node.sdo[index][subindex]
            target.raw = value
        except (SdoCommunicationError, SdoAbortedError) as exc:
            raise CanopenStartError(
                f'{self.layout.describe_node(node.id)}: SDO write 0x{index:04X} = {value} '
                f'failed ({exc})'
            ) from exc

    def _map_drive(self, node) -> None:
        layout = self.layout
        rx, tx = node.rpdo[1], node.tpdo[1]
        for pdo, objects, base in (
            (rx, layout.drive_rx, RPDO_COB_BASE),
            (tx, layout.drive_tx, TPDO_COB_BASE),
        ):
            pdo.read(from_od=True)
            pdo.clear()
            for index, subindex in objects:
                pdo.add_variable(index, subindex)
            pdo.cob_id = base[0] + node.id
            pdo.trans_type = layout.transmission_type
            pdo.enabled = True
        self._save(node, (rx, tx))

    def _map_io(self, node_id: int, node) -> None:
        layout = self.layout
        for pdos, maps, index in (
            (layout.io_rx, node.rpdo, ANALOGUE_OUTPUT_32),
            (layout.io_tx, node.tpdo, ANALOGUE_INPUT_32),
        ):
            mine = {p.number: p for p in pdos if p.node_id == node_id}
            for number, pdo in maps.map.items():
                pdo.read(from_od=True)
                pdo.clear()
                spec = mine.get(number)
                pdo.enabled = spec is not None
                pdo.trans_type = layout.transmission_type
                if spec is not None:
                    pdo.cob_id = spec.cob_id
                    for channel in spec.channels:
                        pdo.add_variable(index, channel)
            self._save(node, maps.map.values())

    def _save(self, node, pdos) -> None:
        from canopen.sdo.exceptions import SdoAbortedError, SdoCommunicationError

        for pdo in pdos:
            if self.layout.configure_via_sdo:
                try:
                    pdo.save()
                except (SdoCommunicationError, SdoAbortedError) as exc:
                    raise CanopenStartError(
                        f'{self.layout.describe_node(node.id)}: writing the PDO mapping '
                        f'failed ({exc})'
                    ) from exc
            else:
                pdo.subscribe()

    # ---- callbacks (network thread) -------------------------------------------------------

    def _on_heartbeat(self, node_id: int, state: int) -> None:
        self._heartbeat_mono[node_id] = time.monotonic()
        self._heartbeat_state[node_id] = state

    def _on_emcy(self, node_id: int, err) -> None:
        with self._lock:
            if err.code == 0:
                self._emcy.pop(node_id, None)
            else:
                self._emcy[node_id] = (
                    f'EMCY 0x{err.code:04X} {err.get_desc() or "(no description)"}, '
                    f'error register 0x{err.register:02X}'
                )

    def _arrived(self, cob_id: int) -> None:
        with self._lock:
            self._received.add(cob_id)
            if self._expected and self._received >= self._expected:
                self._cycle_done.set()

    def _on_drive_tpdo(self, limb: int, pdo) -> None:
        values = {var.index: var.raw for var in pdo.map}
        self._statusword[limb] = int(values.get(STATUSWORD, 0))
        self._macro_m[limb] = self.layout.counts_to_position(values.get(POSITION_ACTUAL, 0))
        self._arrived(pdo.cob_id)

    def _on_io_tpdo(self, node_id: int, pdo) -> None:
        layout = self.layout
        for var in pdo.map:
            limbs = np.flatnonzero((layout.io_ids == node_id) & (layout.io_channel == var.subindex))
            if limbs.size:
                self._tip_m[limbs[0]] = layout.counts_to_tip(var.raw)
        self._arrived(pdo.cob_id)

    # ---- the cycle ------------------------------------------------------------------------

    def _exchange(self) -> None:
        """One SYNC and its TPDOs (bounded wait); records lost PDOs by node."""
        with self._lock:
            self._received = set()
            self._cycle_done.clear()
        if self.layout.sync_producer == 'backend':
            self.network.sync.transmit()
        complete = self._cycle_done.wait(self.layout.pdo_timeout_s)
        self._sync_count += 1
        with self._lock:
            missing = set() if complete else self._expected - self._received
        self._lost = {}
        for cob_id in sorted(missing):
            node_id, number = _node_of_tpdo(cob_id)
            self._lost[node_id] = (
                f'TPDO{number} (COB-ID 0x{cob_id:03X}) lost after SYNC {self._sync_count - 1} '
                f'(waited {self.layout.pdo_timeout_s:g} s)'
            )
        self._lost_total += len(missing)
        for limb in range(N_LIMBS):
            try:
                state = cia402.decode_statusword(int(self._statusword[limb]))
            except cia402.Cia402Error:
                state = cia402.NOT_READY
            self._state[limb] = state
            if state in (cia402.FAULT, cia402.FAULT_REACTION_ACTIVE):
                self._recovering[limb] = True
            elif state == cia402.OPERATION_ENABLED:
                self._recovering[limb] = False
                self._fault_cause[limb] = ''

    def advance(self) -> None:
        self._exchange()

    def read(self) -> tuple[np.ndarray, np.ndarray]:
        return self._macro_m.copy(), self._tip_m.copy()

    def hold(self) -> None:
        self._holding = True
        self._send(np.zeros(N_LIMBS), self._cmd_voltage.copy())

    def apply(self, current_a: np.ndarray, voltage_v: np.ndarray) -> None:
        self._holding = False
        self._send(np.asarray(current_a, float), np.asarray(voltage_v, float))

    def _send(self, current_a: np.ndarray, voltage_v: np.ndarray) -> None:
        layout = self.layout
        self._cmd_current = current_a.copy()
        self._cmd_voltage = voltage_v.copy()
        enabled = np.array([s == cia402.OPERATION_ENABLED for s in self._state])
        self._not_enabled_ticks = np.where(enabled, 0, self._not_enabled_ticks + 1)
        units = layout.current_to_units(current_a)
        for limb, node in enumerate(self.drives):
            controlword = self._next_controlword(limb)
            self._controlword[limb] = controlword
            live = enabled[limb] and controlword == cia402.CW_ENABLE_OPERATION
            self._applied_current[limb] = current_a[limb] if live else 0.0
            pdo = node.rpdo[1]
            for var in pdo.map:
                if var.index == CONTROLWORD:
                    var.raw = controlword
                elif var.index == TARGET_TORQUE:
                    var.raw = int(units[limb]) if live else 0
            pdo.transmit()
        counts = layout.voltage_to_counts(voltage_v)
        for spec in layout.io_rx:
            pdo = self.ios[spec.node_id].rpdo[spec.number]
            for var, limb in zip(pdo.map, spec.limbs, strict=True):
                var.raw = int(counts[limb])
            pdo.transmit()
        if self._holding and layout.fault_reset_in_hold:
            self._restart_stopped_nodes()

    def _next_controlword(self, limb: int) -> int:
        """The controlword of this tick: at most one CiA 402 transition."""
        state = self._state[limb]
        if state == cia402.FAULT:
            if not (self._holding and self.layout.fault_reset_in_hold):
                return cia402.CW_DISABLE_VOLTAGE
            # Fault reset acts on the rising edge of bit 7: alternate 0x80 / 0x00.
            previous = int(self._controlword[limb])
            return (
                cia402.CW_DISABLE_VOLTAGE
                if previous & cia402.CW_FAULT_RESET
                else cia402.CW_FAULT_RESET
            )
        if state in (cia402.FAULT_REACTION_ACTIVE, cia402.NOT_READY):
            return cia402.CW_DISABLE_VOLTAGE
        controlword, _number = cia402.next_controlword(state, cia402.OPERATION_ENABLED)
        return cia402.CW_ENABLE_OPERATION if controlword is None else controlword

    def _restart_stopped_nodes(self) -> None:
        now = time.monotonic()
        for node_id, state in list(self._heartbeat_state.items()):
            if state == NMT_OPERATIONAL:
                continue
            if now - self._nmt_restart_mono.get(node_id, 0.0) < NMT_RESTART_INTERVAL_S:
                continue
            self._nmt_restart_mono[node_id] = now
            self.network[node_id].nmt.state = 'OPERATIONAL'

    # ---- the Backend API ------------------------------------------------------------------

    @property
    def applied_current_a(self) -> np.ndarray:
        return self._applied_current

    @property
    def applied_voltage_v(self) -> np.ndarray:
        return self._cmd_voltage

    def true_tip_position_m(self) -> np.ndarray | None:
        return None if self.simulator is None else self.simulator.plant.tip_position_m

    def fault_reasons(self) -> list[str]:
        """Every present fault condition, each naming the node and the cause."""
        layout = self.layout
        reasons = []
        if self._bus_errors.condition:
            reasons.append(
                f'CAN bus {layout.interface} {layout.channel!r}: {self._bus_errors.condition}'
            )
        with self._lock:
            emcy = dict(self._emcy)
        for limb, node in enumerate(self.drives):
            state = self._state[limb]
            if state in (cia402.FAULT, cia402.FAULT_REACTION_ACTIVE):
                detail = emcy.get(node.id, self._fault_cause[limb] or 'no EMCY received')
                self._fault_cause[limb] = detail
                reasons.append(f'{layout.describe_node(node.id)}: {state} ({detail})')
            elif self._recovering[limb]:
                detail = self._fault_cause[limb] or 'no EMCY received'
                reasons.append(
                    f'{layout.describe_node(node.id)}: FAULT ({detail}) reset, re-enabling: '
                    f'now {state}'
                )
            elif self._not_enabled_ticks[limb] > self.n_ticks_enable:
                reasons.append(
                    f'{layout.describe_node(node.id)}: not OPERATION ENABLED after '
                    f"{layout.enable_timeout_s:g} s ('canopen.timeouts.enable_s'), in {state}"
                )
        now = time.monotonic()
        for node_id in layout.node_ids:
            age = now - self._heartbeat_mono.get(node_id, -np.inf)
            if age > layout.heartbeat_timeout_s:
                reasons.append(
                    f'{layout.describe_node(node_id)}: no heartbeat for {age:.3f} s '
                    f'(consumer timeout {layout.heartbeat_timeout_s:g} s)'
                )
            elif self._heartbeat_state.get(node_id, NMT_OPERATIONAL) != NMT_OPERATIONAL:
                state = self._heartbeat_state[node_id]
                reasons.append(
                    f'{layout.describe_node(node_id)}: NMT state '
                    f'{NMT_STATE_NAMES.get(state, state)} instead of OPERATIONAL'
                )
            if node_id in self._lost:
                reasons.append(f'{layout.describe_node(node_id)}: {self._lost[node_id]}')
            if node_id in emcy and node_id not in layout.drive_ids:
                reasons.append(f'{layout.describe_node(node_id)}: {emcy[node_id]}')
        return reasons

    def check_faults(self) -> str:
        return '; '.join(self.fault_reasons())

    def diagnostics(self) -> dict:
        layout = self.layout
        now = time.monotonic()
        return {
            'canopen_bus': f'{layout.interface} {layout.channel} ({layout.timing.describe()})',
            'canopen_frames_per_cycle': layout.load.frames,
            'canopen_bus_load': float(layout.load.utilisation(layout.rate_hz)),
            'canopen_max_rate_hz': float(layout.load.max_rate_hz),
            'canopen_sync_count': self._sync_count,
            'canopen_lost_pdos': self._lost_total,
            'canopen_drive_states': ', '.join(self._state),
            'canopen_heartbeat_age_s': [
                float(now - self._heartbeat_mono.get(n, -np.inf)) for n in layout.node_ids
            ],
            'canopen_bus_error_frames': self._bus_errors.events,
            'canopen_faults': self.check_faults(),
        }

    def close(self) -> None:
        network = self.network
        self.network = None
        if network is not None:
            try:
                if self.layout.sync_producer == 'timer':
                    network.sync.stop()
                for node_id in network:
                    network[node_id].nmt.state = 'PRE-OPERATIONAL'
            except (can.CanError, RuntimeError) as exc:  # best effort on the way out, logged
                LOG.warning('CANopen close: %s', exc)
            network.disconnect()
        if self.simulator is not None:
            self.simulator.close()
            self.simulator = None


def _node_of_tpdo(cob_id: int) -> tuple[int, int]:
    """(node ID, TPDO number) of a pre-defined-connection-set TPDO COB-ID."""
    for number, base in enumerate(TPDO_COB_BASE, start=1):
        if base < cob_id <= base + 0x7F:
            return cob_id - base, number
    return cob_id, 0
