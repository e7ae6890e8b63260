"""Bad CANopen configurations are refused with a message naming the key and the value."""

import numpy as np
import pytest

from smc_stewart.core.params import ConfigError, load_params
from smc_stewart.hardware.canopen_layout import CanopenLayout, with_canopen_defaults


def params(**overrides):
    p = load_params(('system', 'limb', 'canopen'))
    p.update({f'canopen.{k}': v for k, v in overrides.items()})
    return p


def test_shipped_config_is_valid():
    layout = CanopenLayout(params())
    assert layout.drive_ids.tolist() == [1, 2, 3, 4, 5, 6]
    assert layout.io_channel.tolist() == [1, 2, 3, 4, 5, 6]


def test_defaults_fill_in_under_given_parameters():
    merged = with_canopen_defaults({'canopen.bus.channel': 'mine'})
    assert merged['canopen.bus.channel'] == 'mine'
    assert merged['canopen.drives.node_ids'] == [1, 2, 3, 4, 5, 6]


def test_overlapping_drive_node_ids_are_refused():
    with pytest.raises(
        ConfigError,
        match=r"'canopen.drives.node_ids' = \[1, 2, 3, 3, 5, 6\]: node IDs overlap \(\[3\] used",
    ):
        CanopenLayout(params(**{'drives.node_ids': [1, 2, 3, 3, 5, 6]}))


def test_io_node_id_overlapping_a_drive_is_refused():
    with pytest.raises(
        ConfigError, match=r"'canopen.io.node_ids' = .*node ID\(s\) \[4\] overlap 'canopen.drives"
    ):
        CanopenLayout(params(**{'io.node_ids': [16, 16, 16, 4, 4, 4]}))


def test_node_id_out_of_range_is_refused():
    with pytest.raises(ConfigError, match=r"'canopen.drives.node_ids' .*must be <= 127"):
        CanopenLayout(params(**{'drives.node_ids': [1, 2, 3, 4, 5, 128]}))


def test_unknown_interface_is_refused_with_the_valid_ones():
    with pytest.raises(
        ConfigError,
        match=r"'canopen.bus.interface' = 'vcan0': unknown python-can interface, use one of "
        r".*'socketcan'.*'virtual'",
    ):
        CanopenLayout(params(**{'bus.interface': 'vcan0'}))


def test_rate_over_bus_capacity_is_refused():
    p = params()
    p['rate_hz'] = 5000.0
    with pytest.raises(ConfigError, match=r'over the CAN bus capacity.*highest rate it supports'):
        CanopenLayout(p)


def test_drive_rpdo_without_target_torque_is_refused():
    with pytest.raises(ConfigError, match=r"'canopen.pdo.drive_rx' = \['6040:00'\]: must map"):
        CanopenLayout(params(**{'pdo.drive_rx': ['6040:00']}))


def test_malformed_pdo_entry_is_refused():
    with pytest.raises(ConfigError, match=r"entry '0x6040': must be 'index:subindex' in hex"):
        CanopenLayout(params(**{'pdo.drive_rx': ['0x6040', '6071:00']}))


def test_unmappable_pdo_object_is_refused():
    with pytest.raises(ConfigError, match=r"entry '1017:00': not PDO-mappable"):
        CanopenLayout(params(**{'pdo.drive_tx': ['6041:00', '6064:00', '1017:00']}))


def test_classic_frame_overflow_of_the_drive_tpdo_is_refused():
    overrides = {
        'bus.fd': False,
        'pdo.drive_tx': ['6041:00', '6064:00', '6077:00', '603F:00', '6061:00'],
    }
    p = params(**overrides)
    p['rate_hz'] = 100.0
    with pytest.raises(ConfigError, match='a PDO of 11 bytes does not fit one classic CAN'):
        CanopenLayout(p)


def test_in_process_simulator_needs_the_virtual_bus():
    with pytest.raises(ConfigError, match="'canopen.simulator.in_process' = true needs"):
        CanopenLayout(params(**{'bus.interface': 'socketcan'}))


def test_heartbeat_timeout_not_above_the_period_is_refused():
    with pytest.raises(ConfigError, match="'canopen.heartbeat.consumer_timeout_s' = 0.05"):
        CanopenLayout(params(**{'heartbeat.consumer_timeout_s': 0.05}))


def test_too_many_limbs_on_one_io_module_channel_set_is_counted():
    layout = CanopenLayout(params(**{'io.node_ids': [16, 16, 16, 17, 17, 17]}))
    assert layout.io_channel.tolist() == [1, 2, 3, 1, 2, 3]
    assert [p.node_id for p in layout.io_rx] == [16, 17]


@pytest.mark.parametrize(
    ('method', 'inverse', 'step'),
    [
        ('current_to_units', 'units_to_current', 1e-5),
        ('voltage_to_counts', 'counts_to_voltage', 1e-6),
        ('tip_to_counts', 'counts_to_tip', 1e-10),
    ],
)
def test_scaling_round_trip_is_within_half_a_count(method, inverse, step):
    layout = CanopenLayout(params())
    rng = np.random.default_rng(7)
    values = rng.uniform(-0.3, 0.3, 100) if 'current' in method else rng.uniform(0, 1e-4, 100)
    back = getattr(layout, inverse)(getattr(layout, method)(values))
    assert np.max(np.abs(back - values)) <= 0.5 * step * (1 + 1e-9)


def test_encoder_counts_are_the_ball_screw_travel_per_count():
    layout = CanopenLayout(params())
    # lead / (gear ratio x counts per rev): 1 mm / (29.64 x 2048), Sec. 7.2 rig class.
    assert layout.metres_per_count == pytest.approx(1e-3 / (29.64 * 2048))
    counts = np.array([-3, 0, 12345])
    assert np.array_equal(layout.position_to_counts(layout.counts_to_position(counts)), counts)


def test_target_torque_saturates_at_the_int16_range():
    layout = CanopenLayout(params())
    assert layout.current_to_units(np.array([1.0, -1.0])).tolist() == [32767, -32768]
