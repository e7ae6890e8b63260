"""Plots of a recorded run (``smc-stewart plot BAG OUT.png``).

Panels, from the contract topics (ARCHITECTURE.md section 2):

1. platform translation, reference (``/platform/pose_reference``, dashed) vs measured
   (``/platform/pose``, solid), as displacement from the first reference sample;
2. platform orientation error, reference - measured roll, pitch and yaw (REP 103), one
   axes per angle, each at its own scale (with the reference on a twin axis when it
   rotates);
3. platform pose tracking error, reference - measured, per translation axis;
4. limb tracking errors ``e_i = r_i - y_i`` with ``r_i`` = ``limb_i`` of
   ``/limbs/reference`` and ``y_i`` = ``limb_<i>_tip`` of ``/limbs/state`` (the thesis's
   tracking error e(k) of eq. (2.15)/(4.6) for the dual-stage limb), the reference being
   interpolated linearly onto the state's receive times: one axes and one colour per limb,
   a common scale.

Each panel picks its unit from its data (nm, um, mm or m; nrad, urad, mrad or rad), so a
50 um sigmoid and a 5 nm residual are both readable. The measured pose is the bridge's
forward kinematics of the measured tip positions, so it carries the tip sensors'
quantisation (``sensors.tip_resolution_m``, 1 nm): yaw moves all six limbs by the same
amount (alternating sign), so the measured yaw takes steps of one resolution times the
inverse Jacobian's yaw row (about 6.7 nrad at home), while roll and pitch mix the limbs with
unequal weights and look continuous. That is the sensor, not the plot or the message
(float64 throughout); at their own scales all three angles are readable.

Extra ``--topic`` arguments add one panel each with the numeric fields of that topic. A
missing topic leaves its panel with a note instead of failing. Time is seconds from the
start of the bag (log time).
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from smc_stewart.bag.errors import BagError
from smc_stewart.bag.export import flatten_message
from smc_stewart.bag.reader import BagReader
from smc_stewart.core.rotations import quaternion_to_rpy
from smc_stewart.interfaces import (
    LIMB_NUMBERS,
    LIMBS_REFERENCE,
    LIMBS_STATE,
    N_LIMBS,
    NS_PER_S,
    POSE_MEASURED,
    POSE_REFERENCE,
    reference_joint,
    tip_joint,
)

__all__ = [
    'CONTRACT_TOPICS',
    'PlotData',
    'limb_tracking_errors',
    'load_plot_data',
    'orientation_errors',
    'plot_bag',
    'plot_figure',
    'quaternion_to_rpy',
    'scale_for',
]

CONTRACT_TOPICS = (POSE_REFERENCE, POSE_MEASURED, LIMBS_REFERENCE, LIMBS_STATE)
MAX_EXTRA_SERIES = 12

_LENGTH_UNITS = ((1e-6, 1e9, 'nm'), (1e-3, 1e6, 'um'), (1.0, 1e3, 'mm'))
_ANGLE_UNITS = ((1e-6, 1e9, 'nrad'), (1e-3, 1e6, 'urad'), (1.0, 1e3, 'mrad'))


def scale_for(values: np.ndarray, angle: bool = False) -> tuple[float, str]:
    """(factor, unit) so that ``values * factor`` reads well: below 1e-6 -> nm, ..."""
    finite = np.abs(values[np.isfinite(values)]) if np.size(values) else np.zeros(0)
    peak = float(finite.max()) if finite.size else 0.0
    for limit, factor, unit in _ANGLE_UNITS if angle else _LENGTH_UNITS:
        if peak < limit:
            return factor, unit
    return 1.0, 'rad' if angle else 'm'


class PlotData:
    """Time series pulled from a bag for the plots (times in s from the bag start)."""

    def __init__(self) -> None:
        self.poses: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self.joints: dict[str, tuple[np.ndarray, list[str], np.ndarray]] = {}
        self.extra: dict[str, tuple[np.ndarray, dict[str, np.ndarray]]] = {}


def _pose_series(rows: list[tuple[float, Any]]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    t = np.array([r[0] for r in rows])
    p = np.array([[m.pose.position.x, m.pose.position.y, m.pose.position.z] for _, m in rows])
    q = np.array(
        [
            [m.pose.orientation.x, m.pose.orientation.y, m.pose.orientation.z, m.pose.orientation.w]
            for _, m in rows
        ]
    )
    return t, p, quaternion_to_rpy(q)


def _joint_series(rows: list[tuple[float, Any]]) -> tuple[np.ndarray, list[str], np.ndarray]:
    names = list(rows[0][1].name)
    index = {n: i for i, n in enumerate(names)}
    values = np.full((len(rows), len(names)), np.nan)
    for k, (_, msg) in enumerate(rows):
        for name, position in zip(msg.name, msg.position, strict=False):
            if name in index:
                values[k, index[name]] = position
    return np.array([r[0] for r in rows]), names, values


def load_plot_data(bag: str | os.PathLike, extra_topics: Sequence[str] = ()) -> PlotData:
    """Read the contract topics and ``extra_topics`` from a bag."""
    reader = BagReader(bag)
    missing = [t for t in extra_topics if t not in reader.topics]
    if missing:
        raise BagError(f'topic(s) {missing} not in bag {bag}; it has {sorted(reader.topics)}')
    present = [t for t in CONTRACT_TOPICS if t in reader.topics]
    if not present and not extra_topics:
        raise BagError(
            f'bag {bag} has none of {list(CONTRACT_TOPICS)}; name topics to plot with --topic'
        )
    rows: dict[str, list[tuple[float, Any]]] = {t: [] for t in [*present, *extra_topics]}
    t0 = reader.start_ns
    for msg, decoded in reader.decoded_messages(rows):
        rows[msg.topic].append(((msg.log_time_ns - t0) / NS_PER_S, decoded))
    data = PlotData()
    for topic in present:
        if not rows[topic]:
            continue
        if topic in (POSE_REFERENCE, POSE_MEASURED):
            data.poses[topic] = _pose_series(rows[topic])
        else:
            data.joints[topic] = _joint_series(rows[topic])
    for topic in extra_topics:
        flat = [flatten_message(m) for _, m in rows[topic]]
        keys = [
            k
            for k in dict.fromkeys(k for f in flat for k in f)
            if all(isinstance(f.get(k, 0.0), (int, float)) for f in flat)
            and not k.startswith('header.')
        ][:MAX_EXTRA_SERIES]
        series = {k: np.array([f.get(k, np.nan) for f in flat], dtype=float) for k in keys}
        data.extra[topic] = (np.array([r[0] for r in rows[topic]]), series)
    return data


def limb_tracking_errors(data: PlotData) -> tuple[np.ndarray, np.ndarray] | None:
    """(t, (N, 6) errors [m]) of ``limb_i - limb_i_tip``, or None without both topics.

    NaN where the state's time lies outside the reference's time range.
    """
    if LIMBS_REFERENCE not in data.joints or LIMBS_STATE not in data.joints:
        return None
    t_ref, ref_names, ref = data.joints[LIMBS_REFERENCE]
    t_state, state_names, state = data.joints[LIMBS_STATE]
    errors = np.full((t_state.size, N_LIMBS), np.nan)
    for i in LIMB_NUMBERS:
        if reference_joint(i) not in ref_names or tip_joint(i) not in state_names:
            continue
        r = ref[:, ref_names.index(reference_joint(i))]
        y = state[:, state_names.index(tip_joint(i))]
        ok = np.isfinite(r)
        if ok.sum() < 1:
            continue
        inside = (t_state >= t_ref[ok][0]) & (t_state <= t_ref[ok][-1])
        # Only where the reference is known: no extrapolation beyond its first/last sample.
        errors[:, i - 1] = np.where(inside, np.interp(t_state, t_ref[ok], r[ok]) - y, np.nan)
    return t_state, errors


def _note(ax, text: str) -> None:
    ax.text(0.5, 0.5, text, ha='center', va='center', transform=ax.transAxes, color='0.4')


def orientation_errors(data: PlotData) -> tuple[np.ndarray, np.ndarray] | None:
    """(t, (N, 3) errors [rad]) of reference - measured roll, pitch, yaw, or None.

    The reference's angles (unwrapped) are interpolated linearly onto the measured pose's
    times; the difference is wrapped into [-pi, pi). NaN outside the reference's time range.
    """
    ref = data.poses.get(POSE_REFERENCE)
    meas = data.poses.get(POSE_MEASURED)
    if ref is None or meas is None:
        return None
    t_ref, _, rpy_ref = ref
    t, _, rpy = meas
    inside = (t >= t_ref[0]) & (t <= t_ref[-1])
    errors = np.full((t.size, 3), np.nan)
    for k in range(3):
        reference = np.interp(t, t_ref, np.unwrap(rpy_ref[:, k]))
        wrapped = np.mod(reference - rpy[:, k] + np.pi, 2 * np.pi) - np.pi
        errors[:, k] = np.where(inside, wrapped, np.nan)
    return t, errors


def _layout(n_extra: int) -> list[tuple[str, float]]:
    """(block, height in inches) of each axes row, top to bottom."""
    rows = [('translation', 3.0)]
    rows += [('orientation', 1.7)] * 3
    rows += [('translation_error', 3.0)]
    rows += [('limb', 1.1)] * N_LIMBS
    rows += [('extra', 3.0)] * n_extra
    return rows


def plot_bag(
    bag: str | os.PathLike, out_png: str | os.PathLike, topics: Iterable[str] = ()
) -> Path:
    """Render the plots of a bag to a PNG file and return its path.

    Raises
    ------
    BagError
        Unreadable bag, none of the topics present, or the image cannot be written.
    """
    import matplotlib.pyplot as plt

    fig = plot_figure(bag, topics)
    out = Path(out_png)
    try:
        fig.savefig(out, dpi=110)
    except OSError as exc:
        raise BagError(f'cannot write {out}: {exc.strerror}') from exc
    finally:
        plt.close(fig)
    return out


def plot_figure(bag: str | os.PathLike, topics: Iterable[str] = ()):
    """The matplotlib Figure of :func:`plot_bag` (Agg backend); the caller closes it.

    Each axes has a ``block`` attribute naming its panel: ``translation``,
    ``orientation`` (3: roll, pitch, yaw), ``translation_error``, ``limb`` (6) or ``extra``.
    """
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    extra = list(topics)
    data = load_plot_data(bag, extra)
    rows = _layout(len(extra))
    heights = [h for _, h in rows]
    fig, all_axes = plt.subplots(
        len(rows), 1, figsize=(11, sum(heights) + 1.0), sharex=True,
        gridspec_kw={'height_ratios': heights},
    )  # fmt: skip
    blocks: dict[str, list] = {}
    for (block, _), ax in zip(rows, all_axes, strict=True):
        ax.block = block
        blocks.setdefault(block, []).append(ax)
    fig.suptitle(f'{Path(bag).name}: reference vs measured', fontsize=13)
    ref = data.poses.get(POSE_REFERENCE)
    meas = data.poses.get(POSE_MEASURED)
    origin = ref[1][0] if ref else (meas[1][0] if meas else np.zeros(3))
    colors = ('tab:blue', 'tab:orange', 'tab:green')

    ax = blocks['translation'][0]
    series = [(s, name) for s, name in ((ref, 'reference'), (meas, 'measured')) if s]
    if series:
        factor, unit = scale_for(np.concatenate([s[1] - origin for s, _ in series]))
        for s, name in series:
            style = '--' if name == 'reference' else '-'
            for axis, color in zip('xyz', colors, strict=True):
                k = 'xyz'.index(axis)
                ax.plot(
                    s[0],
                    (s[1][:, k] - origin[k]) * factor,
                    style,
                    color=color,
                    label=f'{axis} {name}',
                )
        ax.set_ylabel(f'displacement [{unit}]')
        ax.legend(ncol=6, fontsize=8, loc='best')
    else:
        _note(ax, f'no {POSE_REFERENCE} / {POSE_MEASURED} in bag')
    ax.set_title('Platform translation (from first reference sample)')

    _plot_orientation_errors(blocks['orientation'], data, colors)

    ax = blocks['translation_error'][0]
    if ref and meas:
        err = np.stack([np.interp(meas[0], ref[0], ref[1][:, k]) for k in range(3)], axis=1)
        err -= meas[1]
        factor, unit = scale_for(err)
        for k, (axis, color) in enumerate(zip('xyz', colors, strict=True)):
            ax.plot(meas[0], err[:, k] * factor, color=color, label=f'e_{axis}')
        ax.set_ylabel(f'error [{unit}]')
        ax.legend(ncol=3, fontsize=8, loc='best')
    else:
        _note(ax, 'needs both platform pose topics')
    ax.set_title('Platform translation error (reference - measured)')

    _plot_limb_errors(blocks['limb'], data, plt.get_cmap('tab10'))

    for ax, topic in zip(blocks.get('extra', []), extra, strict=True):
        t, fields = data.extra[topic]
        for name, values in fields.items():
            ax.plot(t, values, label=name)
        ax.set_title(f'{topic} (numeric fields, as recorded)')
        if fields:
            ax.legend(ncol=4, fontsize=7, loc='best')
        else:
            _note(ax, 'no numeric fields')
    for ax in all_axes:
        ax.grid(True, alpha=0.3)
    all_axes[-1].set_xlabel('time from bag start [s]')
    fig.tight_layout(rect=(0.0, 0.0, 1.0, 1.0 - 0.4 / (sum(heights) + 1.0)))  # room: suptitle
    return fig


def _plot_orientation_errors(axes: list, data: PlotData, colors) -> None:
    """One axes per angle, each in its own unit; the reference on a twin axis if it moves."""
    axes[0].set_title('Platform orientation error (reference - measured; REP 103), own scales')
    errors = orientation_errors(data)
    if errors is None:
        for ax in axes:
            _note(ax, 'needs both platform pose topics')
        return
    t, err = errors
    t_ref, _, rpy_ref = data.poses[POSE_REFERENCE]
    for k, (ax, angle, color) in enumerate(
        zip(axes, ('roll', 'pitch', 'yaw'), colors, strict=True)
    ):
        factor, unit = scale_for(err[:, k], angle=True)
        ax.plot(t, err[:, k] * factor, color=color, lw=0.8, label=f'e_{angle}')
        ax.set_ylabel(f'e_{angle} [{unit}]')
        handles, labels = ax.get_legend_handles_labels()
        top = ax
        reference = rpy_ref[:, k]
        if np.ptp(reference) > 0:  # a rotating reference: show it, on its own scale
            ref_factor, ref_unit = scale_for(reference, angle=True)
            top = ax.twinx()
            top.plot(t_ref, reference * ref_factor, '--', color='0.45', lw=1.0,
                     label=f'{angle} reference')  # fmt: skip
            top.set_ylabel(f'{angle} ref [{ref_unit}]', color='0.45')
            more_handles, more_labels = top.get_legend_handles_labels()
            handles, labels = handles + more_handles, labels + more_labels
        top.legend(handles, labels, ncol=2, fontsize=8, loc='upper right')  # above both


def _plot_limb_errors(axes: list, data: PlotData, cmap) -> None:
    """One axes per limb, one colour each, a common scale so the limbs compare."""
    axes[0].set_title('Limb tracking error e_i = reference limb_i - tip limb_i_tip')
    limb = limb_tracking_errors(data)
    if limb is None:
        for ax in axes:
            _note(ax, f'needs {LIMBS_REFERENCE} and {LIMBS_STATE}')
        return
    t, err = limb
    factor, unit = scale_for(err)
    finite = err[np.isfinite(err)] * factor
    low, high = (float(finite.min()), float(finite.max())) if finite.size else (-1.0, 1.0)
    pad = 0.05 * (high - low) or 1.0
    for i, ax in zip(LIMB_NUMBERS, axes, strict=True):
        ax.plot(t, err[:, i - 1] * factor, color=cmap(i - 1), lw=0.8, label=f'limb {i}')
        ax.set_ylim(low - pad, high + pad)
        ax.set_ylabel(f'e_{i} [{unit}]')
        ax.legend(fontsize=8, loc='upper right')
