"""Tracking figures of a recorded run, matched sample by sample on header stamps.

The platform error is the reference pose (``/platform/pose_reference``) against the pose of
the true limb lengths (``/sim/platform/pose``, simulation only) or, without it, the measured
pose (``/platform/pose``, forward kinematics of the sensed limb lengths); the limb errors are
``/limbs/reference`` against the tip sensor in ``/limbs/state``. Stamps are the tick times, so
every pair is the same instant (no interpolation).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np

from smc_stewart.bag.errors import BagError
from smc_stewart.bag.reader import BagReader
from smc_stewart.interfaces import (
    LIMBS_REFERENCE,
    LIMBS_STATE,
    NS_PER_S,
    POSE_MEASURED,
    POSE_REFERENCE,
    POSE_TRUE,
    REFERENCE_JOINTS,
    TIP_JOINTS,
    sec_nanosec_to_ns,
)


def _stamp_ns(msg) -> int:
    return sec_nanosec_to_ns(msg.header.stamp.sec, msg.header.stamp.nanosec)


@dataclass
class RunSeries:
    """Stamp-aligned series of one run (times in s of the graph's clock)."""

    time_s: np.ndarray
    reference_position_m: np.ndarray  # (N, 3)
    platform_position_m: np.ndarray  # (N, 3), true if available else measured
    platform_source: str
    limb_time_s: np.ndarray
    limb_reference_m: np.ndarray  # (M, 6)
    limb_tip_m: np.ndarray  # (M, 6)


@dataclass
class TrackingMetrics:
    """Named figures (JSON keys of ``metrics.json``)."""

    platform_rms_error_m: float
    platform_max_error_m: float
    platform_px_rms_error_m: float
    platform_px_max_error_m: float
    platform_error_source: str
    limb_rms_error_m: list[float]
    limb_max_error_m: list[float]
    samples: int
    startup_max_error_m: float = 0.0
    segments: list[dict] = field(default_factory=list)

    def to_json(self) -> dict:
        return dict(self.__dict__)


def load_run(bag: str | os.PathLike, from_s: float | None = None) -> RunSeries:
    """Decode the reference, platform and limb topics of a bag and align them on stamps.

    ``from_s``: keep only the samples stamped at or after this time (s of the graph clock;
    a real-time run's figures start when its scenario does).
    """
    reader = BagReader(bag)
    source = POSE_TRUE if POSE_TRUE in reader.topics else POSE_MEASURED
    needed = [POSE_REFERENCE, source, LIMBS_REFERENCE, LIMBS_STATE]
    missing = [t for t in needed if t not in reader.topics]
    if missing:
        raise BagError(f'bag {bag} lacks {missing} needed for tracking figures')
    poses: dict[str, dict[int, tuple[float, float, float]]] = {POSE_REFERENCE: {}, source: {}}
    limb_ref: dict[int, list[float]] = {}
    limb_tip: dict[int, list[float]] = {}
    for msg, decoded in reader.decoded_messages(needed):
        stamp = _stamp_ns(decoded)
        if msg.topic in poses:
            p = decoded.pose.position
            poses[msg.topic][stamp] = (p.x, p.y, p.z)
        elif msg.topic == LIMBS_REFERENCE:
            index = {n: k for k, n in enumerate(decoded.name)}
            limb_ref[stamp] = [decoded.position[index[n]] for n in REFERENCE_JOINTS]
        else:
            index = {n: k for k, n in enumerate(decoded.name)}
            limb_tip[stamp] = [decoded.position[index[n]] for n in TIP_JOINTS]
    first_ns = -1 if from_s is None else int(round(from_s * NS_PER_S))
    common = sorted(s for s in set(poses[POSE_REFERENCE]) & set(poses[source]) if s >= first_ns)
    limb_common = sorted(s for s in set(limb_ref) & set(limb_tip) if s >= first_ns)
    if not common or not limb_common:
        raise BagError(f'bag {bag}: no reference and measurement share a stamp')
    return RunSeries(
        time_s=np.array(common) / NS_PER_S,
        reference_position_m=np.array([poses[POSE_REFERENCE][s] for s in common]),
        platform_position_m=np.array([poses[source][s] for s in common]),
        platform_source='true limb lengths (simulation)'
        if source == POSE_TRUE
        else 'measured limb lengths',
        limb_time_s=np.array(limb_common) / NS_PER_S,
        limb_reference_m=np.array([limb_ref[s] for s in limb_common]),
        limb_tip_m=np.array([limb_tip[s] for s in limb_common]),
    )


def _rms(x: np.ndarray, axis=None) -> np.ndarray:
    return np.sqrt(np.mean(np.square(x), axis=axis))


def tracking_metrics(
    series: RunSeries, segments: list[tuple[str, float, float]] = ()
) -> TrackingMetrics:
    """Platform (position-error norm and p_x) and per-limb RMS / max errors.

    ``segments``: ``(label, start_s, end_s)`` windows reported separately (one per move);
    when given, the whole-run figures span them and ``startup_max_error_m`` is the largest
    error before the first.
    """
    error = series.platform_position_m - series.reference_position_m
    norm = np.linalg.norm(error, axis=1)
    limb_error = series.limb_tip_m - series.limb_reference_m
    rows = []
    for label, start, end in segments:
        sel = (series.time_s >= start) & (series.time_s < end)
        if not np.any(sel):
            continue
        rows.append(
            {
                'segment': label,
                'start_s': float(start),
                'end_s': float(end),
                'platform_rms_error_m': float(_rms(norm[sel])),
                'platform_max_error_m': float(norm[sel].max()),
                'platform_px_rms_error_m': float(_rms(error[sel, 0])),
            }
        )
    startup_max = 0.0
    if segments:
        # The whole-run figures cover the experiment (first move to the end); what comes
        # before is the start-up (the dual-stage scheme re-centring the piezo), reported apart.
        first, last = min(s[1] for s in segments), max(s[2] for s in segments)
        before = series.time_s < first
        startup_max = float(norm[before].max()) if np.any(before) else 0.0
        keep = (series.time_s >= first) & (series.time_s < last)
        error, norm = error[keep], norm[keep]
        limb_keep = (series.limb_time_s >= first) & (series.limb_time_s < last)
        limb_error = limb_error[limb_keep]
    return TrackingMetrics(
        platform_rms_error_m=float(_rms(norm)),
        platform_max_error_m=float(norm.max()),
        platform_px_rms_error_m=float(_rms(error[:, 0])),
        platform_px_max_error_m=float(np.abs(error[:, 0]).max()),
        platform_error_source=series.platform_source,
        limb_rms_error_m=_rms(limb_error, axis=0).tolist(),
        limb_max_error_m=np.abs(limb_error).max(axis=0).tolist(),
        samples=int(norm.size),
        startup_max_error_m=startup_max,
        segments=rows,
    )


def plot_run(series: RunSeries, out_png: str | os.PathLike, title: str = '') -> None:
    """Reference vs platform p_x (mm) and the p_x error (nm) over time."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    t = series.time_s - series.time_s[0]
    home_x = series.reference_position_m[0, 0]
    fig, (ax1, ax2) = plt.subplots(2, 1, sharex=True, figsize=(10, 6.5))
    ax1.plot(t, (series.reference_position_m[:, 0] - home_x) * 1e3, label='reference', lw=1.5)
    ax1.plot(t, (series.platform_position_m[:, 0] - home_x) * 1e3, '--', label='platform', lw=1.0)
    ax1.set_ylabel('p_x (mm)')
    ax1.legend(loc='upper right')
    ax1.grid(True, alpha=0.3)
    ax1.set_title(title or 'Platform p_x: sigmoid references and response')
    err_nm = (series.platform_position_m[:, 0] - series.reference_position_m[:, 0]) * 1e9
    ax2.plot(t, err_nm, lw=0.8, color='C3')
    ax2.set_ylabel('p_x error (nm)')
    ax2.set_xlabel('time (s)')
    ax2.grid(True, alpha=0.3)
    ax2.text(
        0.01, 0.95, f'platform from {series.platform_source}', transform=ax2.transAxes,
        va='top', fontsize=8, color='0.3',
    )  # fmt: skip
    fig.tight_layout()
    fig.savefig(out_png, dpi=110)
    plt.close(fig)
