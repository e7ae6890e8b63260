"""``info``, ``export`` and ``plot`` on a bag of the contract topics (no ROS graph needed)."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from bag_helpers import QOS_RELIABLE_VOLATILE, TYPESTORE, serialize

from smc_stewart.bag.errors import BagError
from smc_stewart.bag.export import csv_name
from smc_stewart.bag.plot import (
    PlotData,
    limb_tracking_errors,
    load_plot_data,
    orientation_errors,
    plot_figure,
    quaternion_to_rpy,
    scale_for,
)
from smc_stewart.bag.writer import BagWriter
from smc_stewart.core.rotations import rpy_to_quaternion

T = TYPESTORE.types
T0_NS = 1_700_000_000_000_000_000
PERIOD_NS = 1_000_000
N_TICKS = 200
TIP_ERROR_M = 1e-9  # limb i lags its reference by i nm


def _header(k: int):
    stamp = T['builtin_interfaces/msg/Time'](sec=k // 1000, nanosec=(k % 1000) * 1_000_000)
    return T['std_msgs/msg/Header'](stamp=stamp, frame_id='base')


def _pose(k: int, x: float):
    P = T['geometry_msgs/msg/Point']
    Q = T['geometry_msgs/msg/Quaternion']
    pose = T['geometry_msgs/msg/Pose'](position=P(x=x, y=0.0, z=0.3), orientation=Q(0, 0, 0, 1))
    return T['geometry_msgs/msg/PoseStamped'](header=_header(k), pose=pose)


def _joints(k: int, names: list[str], positions: list[float]):
    empty = np.zeros(0)
    return T['sensor_msgs/msg/JointState'](
        header=_header(k), name=names, position=np.array(positions), velocity=empty, effort=empty
    )


@pytest.fixture(scope='module')
def contract_bag(tmp_path_factory):
    path = tmp_path_factory.mktemp('cli') / 'run'
    ref_names = [f'limb_{i}' for i in range(1, 7)]
    state_names = [f'limb_{i}_{p}' for i in range(1, 7) for p in ('macro', 'tip')]
    with BagWriter(path) as bag:
        for topic, type_name in (
            ('/platform/pose_reference', 'geometry_msgs/msg/PoseStamped'),
            ('/platform/pose', 'geometry_msgs/msg/PoseStamped'),
            ('/limbs/reference', 'sensor_msgs/msg/JointState'),
            ('/limbs/state', 'sensor_msgs/msg/JointState'),
        ):
            bag.add_topic(topic, type_name, [QOS_RELIABLE_VOLATILE])
        for k in range(N_TICKS):
            t = T0_NS + k * PERIOD_NS
            ramp = k * 1e-7
            bag.write('/platform/pose_reference', serialize(_pose(k, ramp)), t)
            bag.write('/platform/pose', serialize(_pose(k, ramp - 2e-9)), t + 1)
            bag.write('/limbs/reference', serialize(_joints(k, ref_names, [ramp] * 6)), t + 2)
            state = [ramp - (0.0 if p == 'macro' else i * TIP_ERROR_M)
                     for i in range(1, 7) for p in ('macro', 'tip')]  # fmt: skip
            # The state arrives 0.5 ms later: the reference is interpolated onto its times.
            bag.write('/limbs/state', serialize(_joints(k, state_names, state)), t + 500_000)
    return path


def _cli(*args):
    return subprocess.run(
        [sys.executable, '-m', 'smc_stewart.cli', *args],
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_info_json_is_one_document_with_topics_counts_times_and_qos(contract_bag):
    done = _cli('info', str(contract_bag), '--json')
    assert done.returncode == 0, done.stderr
    info = json.loads(done.stdout)
    assert info['message_count'] == 4 * N_TICKS
    assert info['start_ns'] == T0_NS
    assert info['end_ns'] == T0_NS + (N_TICKS - 1) * PERIOD_NS + 500_000
    assert info['duration_s'] == pytest.approx((info['end_ns'] - info['start_ns']) / 1e9)
    state = info['topics']['/limbs/state']
    assert state['type'] == 'sensor_msgs/msg/JointState'
    assert state['count'] == N_TICKS
    assert state['qos'][0]['reliability'] == 'reliable'


def test_info_text_lists_every_topic(contract_bag):
    done = _cli('info', str(contract_bag))
    assert done.returncode == 0, done.stderr
    for topic in ('/platform/pose_reference', '/platform/pose', '/limbs/state'):
        assert topic in done.stdout
    assert 'Messages:          800' in done.stdout


def test_export_writes_one_csv_per_topic_with_flattened_fields(contract_bag, tmp_path):
    done = _cli('export', str(contract_bag), '--csv', str(tmp_path / 'csv'))
    assert done.returncode == 0, done.stderr
    with open(tmp_path / 'csv' / csv_name('/limbs/state'), newline='') as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == N_TICKS
    assert rows[0]['name[1]'] == 'limb_1_tip'
    k = 150
    assert float(rows[k]['position[1]']) == k * 1e-7 - TIP_ERROR_M  # repr keeps every digit
    assert int(rows[k]['log_time_ns']) == T0_NS + k * PERIOD_NS + 500_000
    with open(tmp_path / 'csv' / csv_name('/platform/pose'), newline='') as f:
        pose_rows = list(csv.DictReader(f))
    assert float(pose_rows[0]['pose.position.z']) == 0.3
    assert pose_rows[0]['header.frame_id'] == 'base'


def test_export_of_an_unknown_topic_is_refused(contract_bag, tmp_path):
    done = _cli('export', str(contract_bag), '--csv', str(tmp_path), '--topics', '/nope')
    assert done.returncode == 1
    assert "['/nope'] not in bag" in done.stderr


def test_limb_tracking_error_is_reference_minus_tip(contract_bag):
    t, errors = limb_tracking_errors(load_plot_data(contract_bag))
    assert errors.shape == (N_TICKS, 6)
    # The reference (logged at t + 2 ns) interpolated at the state's time (t + 0.5 ms) is
    # ahead of the tick's value by (0.5 ms - 2 ns) / 1 ms of the ramp step.
    half_tick = (500_000 - 2) / PERIOD_NS * 1e-7
    expected = np.arange(1, 7) * TIP_ERROR_M + half_tick
    np.testing.assert_allclose(errors[:-1], np.tile(expected, (N_TICKS - 1, 1)), atol=1e-15)
    assert np.isnan(errors[-1]).all()  # after the last reference sample: not extrapolated
    assert t[0] == pytest.approx(0.5e-3)


def test_plot_writes_a_png_image(contract_bag, tmp_path):
    out = tmp_path / 'run.png'
    done = _cli('plot', str(contract_bag), str(out), '--topic', '/limbs/state')
    assert done.returncode == 0, done.stderr
    assert done.stdout == ''
    import matplotlib.image

    image = matplotlib.image.imread(out)
    assert image.shape[0] > 1000 and image.shape[1] > 800


def _blocks(fig) -> dict[str, list]:
    blocks: dict[str, list] = {}
    for ax in fig.axes:
        if hasattr(ax, 'block'):  # twin axes (a rotating reference) have none
            blocks.setdefault(ax.block, []).append(ax)
    return blocks


def test_plot_limb_panel_has_six_colours_with_a_legend_on_one_scale(contract_bag):
    import matplotlib.pyplot as plt
    from matplotlib.colors import to_hex

    fig = plot_figure(contract_bag)
    try:
        limb = _blocks(fig)['limb']
        assert len(limb) == 6
        colours = [to_hex(ax.lines[0].get_color()) for ax in limb]
        assert len(set(colours)) == 6
        labels = [t.get_text() for ax in limb for t in ax.get_legend().get_texts()]
        assert labels == [f'limb {i}' for i in range(1, 7)]
        assert len({ax.get_ylim() for ax in limb}) == 1  # the limbs compare at a glance
        # limb i lags by i nm (plus half a tick of the ramp): each trace is its own limb.
        means = [np.nanmean(ax.lines[0].get_ydata()) for ax in limb]
        np.testing.assert_allclose(np.diff(means), 1.0, rtol=1e-6)  # nm
    finally:
        plt.close(fig)


def _pose_data(t, rpy_ref, rpy_meas) -> PlotData:
    data = PlotData()
    zeros = np.zeros((t.size, 3))
    data.poses['/platform/pose_reference'] = (t, zeros, np.asarray(rpy_ref))
    data.poses['/platform/pose'] = (t + 1e-4, zeros, np.asarray(rpy_meas))
    return data


def test_orientation_errors_are_reference_minus_measured_each_angle():
    t = np.arange(100) * 1e-3
    ref = np.stack([0 * t, 0 * t, 0.2 * t], axis=1)  # a yaw ramp, 0.2 rad/s
    lag = np.array([3e-9, -2e-8, 5e-6])
    t_out, err = orientation_errors(_pose_data(t, ref, ref + 0.2e-4 * np.array([0, 0, 1]) - lag))
    np.testing.assert_allclose(t_out, t + 1e-4)
    np.testing.assert_allclose(err[:-1], np.tile(lag, (99, 1)), rtol=0, atol=1e-15)
    assert np.isnan(err[-1]).all()  # after the last reference sample: not extrapolated
    # Across +-pi the error is the short way round, not 2 pi.
    wrapped = np.full((t.size, 3), np.pi - 1e-3)
    _, err = orientation_errors(_pose_data(t, wrapped, -wrapped))
    np.testing.assert_allclose(err[:-1], -2e-3, rtol=0, atol=1e-12)


@pytest.fixture(scope='module')
def rotating_bag(tmp_path_factory):
    """A yaw ramp to 995 urad; measured: roll 10 nrad, pitch 5 urad, yaw 2 nrad behind."""
    path = tmp_path_factory.mktemp('rot') / 'run'
    Q = T['geometry_msgs/msg/Quaternion']
    with BagWriter(path) as bag:
        for topic in ('/platform/pose_reference', '/platform/pose'):
            bag.add_topic(topic, 'geometry_msgs/msg/PoseStamped', [QOS_RELIABLE_VOLATILE])
        for k in range(N_TICKS):
            yaw = 1e-3 * k / N_TICKS
            for topic, rpy, dt in (
                ('/platform/pose_reference', (0.0, 0.0, yaw), 0),
                ('/platform/pose', (-1e-8, -5e-6, yaw - 2e-9), 1),
            ):
                msg = _pose(k, 0.0)
                msg.pose.orientation = Q(*rpy_to_quaternion(np.array(rpy)))
                bag.write(topic, serialize(msg), T0_NS + k * PERIOD_NS + dt)
    return path


def test_plot_orientation_panel_shows_each_angle_at_its_own_scale(rotating_bag):
    import matplotlib.pyplot as plt

    fig = plot_figure(rotating_bag)
    try:
        axes = _blocks(fig)['orientation']
        assert [ax.get_ylabel() for ax in axes] == [
            'e_roll [nrad]', 'e_pitch [urad]', 'e_yaw [nrad]'
        ]  # fmt: skip
        peaks = [np.nanmax(np.abs(ax.lines[0].get_ydata())) for ax in axes]
        np.testing.assert_allclose(peaks, [10.0, 5.0, 2.0], rtol=5e-3)  # + 1 ns of the ramp
        twins = [ax for ax in fig.axes if not hasattr(ax, 'block')]
        assert [ax.get_ylabel() for ax in twins] == ['yaw ref [urad]']  # only yaw rotates
    finally:
        plt.close(fig)


def test_plot_of_a_bag_without_plot_topics_is_refused(tmp_path):
    with BagWriter(tmp_path / 'other') as bag:
        bag.add_topic('/chatter', 'std_msgs/msg/String', [QOS_RELIABLE_VOLATILE])
    with pytest.raises(BagError, match='has none of'):
        load_plot_data(tmp_path / 'other')


@pytest.mark.parametrize(
    ('peak', 'angle', 'unit'),
    [(5e-9, False, 'nm'), (5e-5, False, 'um'), (2e-3, False, 'mm'), (2.0, False, 'm'),
     (3e-4, True, 'urad'), (0.2, True, 'mrad')],
)  # fmt: skip
def test_scale_picks_a_readable_unit(peak, angle, unit):
    assert scale_for(np.array([0.0, -peak]), angle=angle)[1] == unit


def test_quaternion_to_rpy_follows_rep103():
    roll, pitch, yaw = 0.1, -0.2, 0.3
    cr, sr = np.cos(roll / 2), np.sin(roll / 2)
    cp, sp = np.cos(pitch / 2), np.sin(pitch / 2)
    cy, sy = np.cos(yaw / 2), np.sin(yaw / 2)
    q = [
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
        cr * cp * cy + sr * sp * sy,
    ]
    np.testing.assert_allclose(quaternion_to_rpy(np.array([q]))[0], [roll, pitch, yaw])


def test_plot_rpy_is_the_closed_form_it_replaced():
    """The plots use core.rotations; on unit quaternions it gives what the plot's own closed
    form gave (to round-off), and it also normalises a quaternion that is not unit."""
    rng = np.random.default_rng(7)
    q = rng.normal(size=(2000, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    x, y, z, w = q.T
    closed_form = np.stack(
        [
            np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y)),
            np.arcsin(np.clip(2.0 * (w * y - z * x), -1.0, 1.0)),
            np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)),
        ],
        axis=1,
    )
    rpy = quaternion_to_rpy(q)
    assert rpy.shape == (2000, 3)
    np.testing.assert_allclose(rpy, closed_form, rtol=0, atol=1e-12)
    np.testing.assert_allclose(quaternion_to_rpy(3.0 * q), rpy, rtol=0, atol=1e-12)


def test_info_of_a_missing_bag_fails_with_one_line(tmp_path):
    done = _cli('info', str(tmp_path / 'nothing'), '--json')
    assert done.returncode == 1
    assert done.stdout == ''
    assert done.stderr.strip().endswith('does not exist')
    assert Path(tmp_path / 'nothing').exists() is False
