"""CAN bus load of the cyclic PDO exchange: frames per cycle, bits per frame, highest rate.

ARCHITECTURE.md section 5: the bus, not the CPU, caps the loop rate of the CANopen
back-end. Every loop period carries one SYNC and the process-data objects of every node;
this module counts their worst-case bit times (stuff bits included) for classic CAN and for
CAN FD with bit-rate switching, so the back-end can refuse a rate the bus cannot carry and
say which rate it can.

Frame lengths (11-bit identifiers, ISO 11898-1:2015):

- classic CAN, ``n`` data bytes: ``44 + 8 n`` bits from SOF to the end of EOF, plus the
  3-bit interframe space; the ``34 + 8 n`` bits from SOF to the end of the CRC are stuffed,
  worst case one stuff bit per 4 bits after the first: ``floor((34 + 8 n - 1) / 4)``.
- CAN FD (FDF = 1, BRS = 1): SOF, identifier, RRS, IDE, FDF, res, BRS (17 bits) and ACK,
  ACK delimiter, EOF, IFS (12 bits) at the nominal rate; ESI, DLC, the data (padded to a
  valid DLC length), the stuff count (4 bits), CRC-17 (``n <= 16``) or CRC-21 and the CRC
  delimiter at the data rate. Dynamic stuffing worst case over SOF..data as above, split
  between the phases; fixed stuff bits, one per 4 bits, in the stuff count + CRC field.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

__all__ = [
    'BusTiming',
    'CycleLoad',
    'classic_frame_bits',
    'fd_frame_time_s',
    'fd_payload_length',
    'cycle_load',
]

CLASSIC_MAX_DATA = 8  # bytes
FD_MAX_DATA = 64  # bytes
FD_LENGTHS = (0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64)  # valid CAN FD lengths


def classic_frame_bits(n_bytes: int) -> int:
    """Worst-case bits of a classic base-format data frame with ``n_bytes`` of data (+IFS)."""
    if not 0 <= n_bytes <= CLASSIC_MAX_DATA:
        raise ValueError(f'classic CAN frame data length {n_bytes}: must be 0..8 bytes')
    stuffed = 34 + 8 * n_bytes
    return 44 + 8 * n_bytes + 3 + (stuffed - 1) // 4


def fd_payload_length(n_bytes: int) -> int:
    """The CAN FD data length a payload of ``n_bytes`` is padded to (next valid DLC)."""
    for length in FD_LENGTHS:
        if length >= n_bytes:
            return length
    raise ValueError(f'CAN FD frame data length {n_bytes}: must be 0..64 bytes')


def fd_frame_time_s(n_bytes: int, nominal_bitrate: float, data_bitrate: float) -> float:
    """Worst-case duration (s) of a CAN FD base-format frame with bit-rate switching."""
    n = fd_payload_length(n_bytes)
    arbitration = 17  # SOF, 11-bit id, RRS, IDE, FDF, res, BRS
    tail = 12  # ACK slot, ACK delimiter, 7-bit EOF, 3-bit IFS
    data_phase = 1 + 4 + 8 * n  # ESI, DLC, data
    dynamic = (arbitration + data_phase - 1) // 4
    dynamic_nominal = (arbitration - 1) // 4
    crc = 17 if n <= 16 else 21
    fixed = -(-(4 + crc) // 4)  # one fixed stuff bit per 4 bits of stuff count + CRC
    nominal_bits = arbitration + tail + dynamic_nominal
    data_bits = data_phase + (dynamic - dynamic_nominal) + 4 + crc + fixed + 1
    return nominal_bits / nominal_bitrate + data_bits / data_bitrate


@dataclass(frozen=True)
class BusTiming:
    """Bit rates of the bus (bit/s); ``data_bitrate`` applies to CAN FD only."""

    bitrate: float = 1_000_000.0
    fd: bool = False
    data_bitrate: float = 1_000_000.0

    def frame_time_s(self, n_bytes: int) -> float:
        """Worst-case time on the wire (s) of one frame with ``n_bytes`` of data."""
        if self.fd:
            return fd_frame_time_s(n_bytes, self.bitrate, self.data_bitrate)
        return classic_frame_bits(n_bytes) / self.bitrate

    @property
    def max_data(self) -> int:
        return FD_MAX_DATA if self.fd else CLASSIC_MAX_DATA

    def describe(self) -> str:
        if self.fd:
            return f'CAN FD {self.bitrate / 1e6:g}/{self.data_bitrate / 1e6:g} Mbit/s'
        return f'classic CAN {self.bitrate / 1e6:g} Mbit/s'


@dataclass(frozen=True)
class CycleLoad:
    """Load of one loop cycle on the bus.

    Attributes
    ----------
    frames : int
        Frames per cycle (SYNC + every PDO).
    cycle_time_s : float
        Worst-case bus time of one cycle (s).
    max_utilisation : float
        The fraction of the bus the cyclic traffic may use (the rest is left to SDO,
        heartbeat and EMCY traffic, and to error frames and retransmissions).
    """

    frames: int
    cycle_time_s: float
    max_utilisation: float
    timing: BusTiming

    def utilisation(self, rate_hz: float) -> float:
        """Bus load (0..) of the cyclic traffic at ``rate_hz``."""
        return self.cycle_time_s * rate_hz

    @property
    def max_rate_hz(self) -> float:
        """The highest loop rate whose load stays within ``max_utilisation``."""
        return self.max_utilisation / self.cycle_time_s

    def frames_per_s(self, rate_hz: float) -> float:
        return self.frames * rate_hz


def cycle_load(
    pdo_bytes: Sequence[int], timing: BusTiming, max_utilisation: float = 0.8
) -> CycleLoad:
    """Bus time of one cycle: a SYNC (no data) plus one frame per entry of ``pdo_bytes``.

    Raises
    ------
    ValueError
        If a PDO is longer than a frame carries (8 bytes classic, 64 bytes CAN FD).
    """
    if not 0.0 < max_utilisation <= 1.0:
        raise ValueError(f'max_utilisation {max_utilisation}: must be in (0, 1]')
    for n in pdo_bytes:
        if not 0 <= n <= timing.max_data:
            raise ValueError(
                f'a PDO of {n} bytes does not fit one {timing.describe()} frame '
                f'(max {timing.max_data} bytes)'
            )
    total = timing.frame_time_s(0) + sum(timing.frame_time_s(n) for n in pdo_bytes)
    return CycleLoad(1 + len(pdo_bytes), total, max_utilisation, timing)
