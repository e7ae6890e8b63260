"""Plots of ``smc-stewart bench tracking`` (``--plot-dir DIR``): one PNG per scenario group.

Each scenario gets one panel with every controller's error over time, as the RMS over
consecutive 20 ms windows on a logarithmic axis: the dual stage's nanometres and the single
stage's or PID's hundreds of nanometres read on the same panel, and a window's RMS does not
dip to zero where the error crosses it. The move itself is shaded. Errors are the rows' own
(true piezo extension, limb tip, or platform position from forward kinematics of the true
limb lengths; see :mod:`smc_stewart.benchmarks.tracking`).
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path

import numpy as np

__all__ = ['Trace', 'plot_group', 'plot_traces', 'windowed_rms']

WINDOW_S = 0.02
COLOURS = {
    'smc_dob_dual': 'tab:blue',
    'smc_dob': 'tab:blue',
    'smc_dob_single': 'tab:orange',
    'pid_dual': 'tab:green',
    'pid_single': 'tab:red',
}


class Trace:
    """One row's error signal: ``time_s`` (N,), ``error_m`` (N,), the scored window and the
    move's span (s, for shading; None for none)."""

    def __init__(self, time_s, error_m, move_s: tuple[float, float] | None = None):
        self.time_s = np.asarray(time_s, float)
        self.error_m = np.asarray(error_m, float)
        if self.time_s.shape != self.error_m.shape:
            raise ValueError(
                f'time {self.time_s.shape} and error {self.error_m.shape} differ in shape'
            )
        self.move_s = move_s


def windowed_rms(time_s: np.ndarray, error_m: np.ndarray, window_s: float = WINDOW_S):
    """(window centre times, RMS of ``error_m`` in consecutive windows of ``window_s``)."""
    if time_s.size < 2:
        return time_s.copy(), np.abs(error_m)
    period = float(np.median(np.diff(time_s)))
    per = max(1, int(round(window_s / period)))
    n = error_m.size // per
    if n == 0:
        return time_s[:1], np.sqrt(np.mean(error_m**2, keepdims=True))
    e = error_m[: n * per].reshape(n, per)
    t = time_s[: n * per].reshape(n, per).mean(axis=1)
    return t, np.sqrt(np.mean(e * e, axis=1))


def plot_group(
    group: str, traces: Mapping[str, Mapping[str, Trace]], out_png: str | os.PathLike
) -> Path:
    """One figure for ``group``: a panel per scenario, a line per controller."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    scenarios = list(traces)
    fig, axes = plt.subplots(
        len(scenarios), 1, figsize=(10, 2.6 * len(scenarios) + 0.6), squeeze=False
    )
    fig.suptitle(
        f'bench tracking, {group} scenarios: error RMS over {WINDOW_S * 1e3:.0f} ms windows',
        fontsize=12,
    )
    for ax, scenario in zip(axes[:, 0], scenarios, strict=True):
        shaded = False
        for controller, trace in traces[scenario].items():
            t, rms = windowed_rms(trace.time_s, trace.error_m)
            total = float(np.sqrt(np.mean(trace.error_m**2)))
            ax.semilogy(
                t, np.maximum(rms, 1e-12) * 1e9, color=COLOURS.get(controller),
                label=f'{controller} ({total * 1e9:.1f} nm RMS)',
            )  # fmt: skip
            if trace.move_s is not None and not shaded:
                ax.axvspan(*trace.move_s, color='0.92', zorder=0)
                shaded = True
        ax.set_title(scenario, fontsize=10, loc='left')
        ax.set_ylabel('error (nm)')
        ax.grid(True, which='both', alpha=0.3)
        ax.legend(fontsize=8, loc='upper right')
    axes[-1, 0].set_xlabel('time (s)')
    fig.tight_layout()
    out = Path(out_png)
    fig.savefig(out, dpi=90)
    plt.close(fig)
    return out


def plot_traces(
    traces: Mapping[str, Mapping[str, Mapping[str, Trace]]], out_dir: str | os.PathLike
) -> list[Path]:
    """``traces[group][scenario][controller]`` -> ``out_dir/tracking_<group>.png`` each."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    return [
        plot_group(group, scenarios, out / f'tracking_{group}.png')
        for group, scenarios in traces.items()
        if scenarios
    ]
