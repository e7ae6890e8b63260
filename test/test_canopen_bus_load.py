"""Bus load of the cyclic PDO exchange and the refusal of a rate over capacity."""

import pytest

from smc_stewart.core.params import ConfigError, load_params
from smc_stewart.hardware.bus_load import (
    BusTiming,
    classic_frame_bits,
    cycle_load,
    fd_frame_time_s,
    fd_payload_length,
)
from smc_stewart.hardware.canopen_layout import CanopenLayout

CLASSIC = BusTiming(1_000_000.0, False, 1_000_000.0)
FD_1_8 = BusTiming(1_000_000.0, True, 8_000_000.0)


def params(**overrides):
    p = load_params(('system', 'limb', 'canopen'))
    p.update({f'canopen.{k}' if k != 'rate_hz' else k: v for k, v in overrides.items()})
    return p


def test_classic_frame_worst_case_is_135_bits_for_8_bytes():
    # 111 bits + 24 stuff bits incl. the 3-bit interframe space (Davis et al. 2007).
    assert classic_frame_bits(8) == 135


def test_classic_sync_frame_is_55_bits():
    assert classic_frame_bits(0) == 55


def test_classic_frame_grows_by_ten_bits_per_data_byte_worst_case():
    assert [classic_frame_bits(n + 1) - classic_frame_bits(n) for n in range(8)] == [
        10, 10, 10, 10, 10, 10, 10, 10,
    ]  # fmt: skip


def test_classic_frame_longer_than_8_bytes_is_refused():
    with pytest.raises(ValueError, match='must be 0..8 bytes'):
        classic_frame_bits(9)


@pytest.mark.parametrize(('n', 'padded'), [(0, 0), (8, 8), (9, 12), (24, 24), (33, 48)])
def test_fd_payload_is_padded_to_the_next_valid_length(n, padded):
    assert fd_payload_length(n) == padded


def test_fd_payload_over_64_bytes_is_refused():
    with pytest.raises(ValueError, match='must be 0..64 bytes'):
        fd_payload_length(65)


def test_fd_without_rate_switch_is_longer_than_classic():
    # CAN FD at one bit rate carries a longer CRC and the stuff count: never shorter.
    for n in range(9):
        assert fd_frame_time_s(n, 1e6, 1e6) > classic_frame_bits(n) / 1e6


def test_fd_data_phase_shrinks_with_the_data_bitrate():
    assert fd_frame_time_s(8, 1e6, 8e6) < fd_frame_time_s(8, 1e6, 2e6) < 135e-6


def test_cycle_counts_sync_and_every_pdo():
    load = cycle_load([4, 6], CLASSIC)
    assert load.frames == 3
    assert load.cycle_time_s == pytest.approx((55 + 95 + 115) * 1e-6)


def test_cycle_max_rate_is_the_utilisation_limit_over_the_cycle_time():
    load = cycle_load([8] * 6, CLASSIC, max_utilisation=0.5)
    assert load.max_rate_hz == pytest.approx(0.5 / ((55 + 6 * 135) * 1e-6))


def test_pdo_longer_than_a_frame_is_refused():
    with pytest.raises(ValueError, match='does not fit one classic CAN 1 Mbit/s frame'):
        cycle_load([12], CLASSIC)


def test_default_layout_is_15_frames_and_fits_1khz_on_can_fd():
    layout = CanopenLayout(params())
    assert layout.load.frames == 15  # SYNC + 6 x (RPDO + TPDO) + I/O RPDO + I/O TPDO
    assert layout.load.utilisation(1000.0) == pytest.approx(0.695, abs=0.001)
    assert layout.load.max_rate_hz == pytest.approx(1151, abs=1)


def test_classic_can_packs_two_analogue_channels_per_pdo():
    layout = CanopenLayout(params(**{'bus.fd': False, 'rate_hz': 300.0}))
    assert [len(p.channels) for p in layout.io_rx] == [2, 2, 2]
    assert layout.load.frames == 19


def test_1khz_on_classic_can_is_refused_with_the_highest_rate():
    with pytest.raises(
        ConfigError,
        match=r"'rate_hz' = 1000: over the CAN bus capacity: 19 frames per cycle take 2125 us.*"
        r'highest rate it supports is 376 Hz; CAN FD 1/8 Mbit/s supports up to 1151 Hz',
    ):
        CanopenLayout(params(**{'bus.fd': False}))


def test_can_fd_over_capacity_names_the_classic_ceiling_too():
    with pytest.raises(
        ConfigError,
        match=r"'rate_hz' = 2000: .*highest rate it supports is 1151 Hz; classic CAN 1 Mbit/s "
        r'supports up to 376 Hz',
    ):
        CanopenLayout(params(rate_hz=2000.0))


def test_one_io_node_per_limb_needs_more_frames_than_a_shared_module():
    per_limb = CanopenLayout(params(**{'io.node_ids': [11, 12, 13, 14, 15, 16], 'rate_hz': 500.0}))
    assert per_limb.load.frames == 25
    assert per_limb.load.max_rate_hz < CanopenLayout(params()).load.max_rate_hz
