"""``smc-stewart bench report``: run the benchmarks, keep their JSON, render the results.

Each part runs one benchmark (or a few runs of one) and writes ``DIR/<part>.json``: an
envelope ``{"part", "schema", "quick", "commands", "report_command", "stamp", "result"}``
whose ``result`` is what the benchmark's own verb prints (tracking: ``{"rows": [the verb's
rows], "plots": [PNG names]}``; rate: ``{"composed": ..., "record": ...}``), ``commands``
the verbs that reproduce it, and ``stamp`` when (UTC), at which commit (``dirty`` when the
tree differs from it, the report's own outputs aside), on which machine (cores, CPU model
from ``/proc/cpuinfo``), under which load (load average at the part's start and end) and
with how much CPU the hypervisor took meanwhile (``host_steal_s``) it was measured.
docs/results.md and the README's headline table are rendered from these files only
(:mod:`smc_stewart.benchmarks.report_markdown`), so ``--from-json DIR`` re-renders them
without measuring, and the committed JSON beside results.md is the source of every figure.

Parts, in the order they run (:data:`PARTS`):

========== ====================================================== =======================
part       full                                                   ``--quick``
========== ====================================================== =======================
canopen    bus load of the configured PDO layout (computed)       the same
tracking   ``bench tracking`` every row, with the plots           the same
kinematics ``bench kinematics`` (10,000 poses, 5 timing runs)     200 poses, 1 run
recorder   ``bench recorder --duration 10``                       1 s
rate       ``bench rate --duration 60``, then with ``--record``   1 s each
sweep      ``bench rate --separate --sweep --duration 15``        not run (``--only sweep``:
                                                                  100 Hz for 1 s)
========== ====================================================== =======================
"""

from __future__ import annotations

import dataclasses
import datetime as dt
import json
import os
import platform
import shlex
import subprocess
import tempfile
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from smc_stewart.benchmarks import report_markdown as md
from smc_stewart.benchmarks.rate import steal_s

__all__ = [
    'PARTS',
    'QUICK_PARTS',
    'ReportError',
    'load_parts',
    'machine',
    'make_context',
    'render',
    'run_part',
    'write_json',
    'write_readme',
    'write_results',
]

SCHEMA = 1
PARTS = ('canopen', 'tracking', 'kinematics', 'recorder', 'rate', 'sweep')
QUICK_PARTS = ('canopen', 'tracking', 'kinematics', 'recorder', 'rate')
DEFAULT_OUT = Path('docs/results.md')
DEFAULT_JSON_DIR = Path('docs/results')
# The drawing of the configured platform, beside the results (README's picture).
PLATFORM_FIGURE = 'platform.png'
SOURCE_ROOT = Path(__file__).resolve().parents[2]  # the checkout this package runs from


@dataclasses.dataclass(frozen=True)
class Sizes:
    """How much each part measures (the full report, or ``--quick``)."""

    rate_duration_s: float = 60.0
    sweep_duration_s: float = 15.0
    sweep_rates_hz: tuple[float, ...] = ()  # () = run_rate_sweep's ladder and bisection
    recorder_duration_s: float = 10.0
    kinematics: tuple[tuple[str, int], ...] = ()  # run_kinematics_benchmark keywords


FULL = Sizes()
QUICK = Sizes(
    rate_duration_s=1.0,
    sweep_duration_s=1.0,
    sweep_rates_hz=(100.0,),
    recorder_duration_s=1.0,
    kinematics=(('poses', 200), ('repeats', 1), ('ik_batch', 2000), ('tracking_ticks', 500),
                ('calls', 100)),
)  # fmt: skip


class ReportError(ValueError):
    """A part's JSON cannot be used (unreadable, or not a report envelope)."""


@dataclasses.dataclass(frozen=True)
class Context:
    """What a part needs besides its size: where plots and logs go, and how to tell."""

    sizes: Sizes
    quick: bool
    plot_dir: Path
    work_dir: Path
    log: Callable[[str], None]


# ---- stamps ------------------------------------------------------------------------------


def _utc_now() -> str:
    return dt.datetime.now(dt.UTC).strftime('%Y-%m-%dT%H:%M:%SZ')


def cpu_model(cpuinfo: Path = Path('/proc/cpuinfo')) -> str:
    """The first ``model name`` of /proc/cpuinfo (``Hardware`` / ``Processor`` on ARM)."""
    try:
        text = cpuinfo.read_text(errors='replace')
    except OSError:
        return platform.processor() or 'unknown'
    for key in ('model name', 'Hardware', 'Processor', 'cpu model'):
        for line in text.splitlines():
            name, _, value = line.partition(':')
            if name.strip() == key and value.strip():
                return value.strip()
    return platform.processor() or 'unknown'


def machine() -> dict[str, Any]:
    """Cores, CPU model, memory, kernel and Python of this machine."""
    memory_gb = None
    try:
        for line in Path('/proc/meminfo').read_text().splitlines():
            if line.startswith('MemTotal:'):
                memory_gb = round(int(line.split()[1]) / 1024**2, 1)  # kB -> GiB
    except (OSError, ValueError, IndexError):
        pass
    return {
        'cores': os.cpu_count(),
        'cpu_model': cpu_model(),
        'memory_gib': memory_gb,
        'kernel': platform.release(),
        'python': platform.python_version(),
    }


def _git(*args: str) -> str | None:
    try:
        done = subprocess.run(
            ['git', '-C', str(SOURCE_ROOT), *args], capture_output=True, text=True, timeout=30
        )  # fmt: skip
    except (OSError, subprocess.TimeoutExpired):
        return None
    return done.stdout if done.returncode == 0 else None


def git_state(outputs: Sequence[Path] = ()) -> dict[str, Any]:
    """``{"commit", "dirty"}`` of the checkout this package runs from (None, None outside a
    git checkout). Dirty: a tracked file differs from the commit or an untracked file exists,
    the report's own ``outputs`` (files or directories) aside."""
    commit = _git('rev-parse', 'HEAD')
    top = _git('rev-parse', '--show-toplevel')
    if commit is None or top is None:
        return {'commit': None, 'dirty': None}
    status = _git('status', '--porcelain=v1', '-z', '--untracked-files=all') or ''
    root = Path(top.strip())
    skip = [Path(os.path.abspath(p)) for p in outputs]
    dirty = False
    entries = iter(status.split('\0'))
    for entry in entries:
        if not entry:
            continue
        if entry[0] in 'RC':  # a rename or copy: the source path follows as its own entry
            next(entries, None)
        path = root / entry[3:]
        if not any(path == p or p in path.parents for p in skip):
            dirty = True
            break
    return {'commit': commit.strip(), 'dirty': dirty}


# ---- the parts ---------------------------------------------------------------------------


def _part_canopen(ctx: Context) -> tuple[Any, list[str]]:
    from smc_stewart.benchmarks.bus_load import bus_load_table

    return bus_load_table(), ['smc-stewart bench canopen']


def _part_tracking(ctx: Context) -> tuple[Any, list[str]]:
    from smc_stewart.benchmarks.platform_figure import draw_platform
    from smc_stewart.benchmarks.tracking import GROUPS, run
    from smc_stewart.benchmarks.tracking_plot import plot_traces
    from smc_stewart.core.params import load_params

    params = load_params(['system', 'platform', 'limb'])
    traces: dict = {}

    def progress(done: int, total: int, group: str) -> None:
        ctx.log(f'  tracking: {done}/{total} groups ({group} done)')

    rows = run(params, tuple(GROUPS), progress=progress, traces=traces)
    written = plot_traces(traces, ctx.plot_dir)
    draw_platform(params, ctx.plot_dir / PLATFORM_FIGURE)  # the geometry these rows ran on
    result = [row.to_json() for row in rows]
    command = f'smc-stewart bench tracking --plot-dir {shlex.quote(str(ctx.plot_dir))}'
    return {'rows': result, 'plots': [p.name for p in written]}, [command]


def _part_kinematics(ctx: Context) -> tuple[Any, list[str]]:
    from smc_stewart.benchmarks.kinematics import run_kinematics_benchmark

    keywords = dict(ctx.sizes.kinematics)
    result = run_kinematics_benchmark(**keywords, progress=lambda s: ctx.log(f'  kinematics: {s}'))
    options = ''.join(f' --{k.replace("_", "-")} {v}' for k, v in ctx.sizes.kinematics)
    return result, [f'smc-stewart bench kinematics{options}']


def _part_recorder(ctx: Context) -> tuple[Any, list[str]]:
    from smc_stewart.benchmarks.recorder import run_recorder_benchmark

    duration = ctx.sizes.recorder_duration_s
    result = run_recorder_benchmark(
        duration, work_dir=Path(tempfile.mkdtemp(prefix='recorder_', dir=ctx.work_dir)),
        progress=lambda s: ctx.log(f'  recorder: {s}'),
    )  # fmt: skip
    return result, [f'smc-stewart bench recorder --duration {duration:g}']


def _without_bag_path(result: dict) -> dict:
    """A rate result without the temporary bag's path (the JSON is committed)."""
    recorder = result.get('recorder')
    if isinstance(recorder, dict):
        result = {**result, 'recorder': {k: v for k, v in recorder.items() if k != 'bag'}}
    return result


def _part_rate(ctx: Context) -> tuple[Any, list[str]]:
    from smc_stewart.benchmarks.rate import run_rate_benchmark
    from smc_stewart.core.params import configured_rate_hz

    rate_hz = configured_rate_hz()
    duration = ctx.sizes.rate_duration_s
    result = {}
    commands = []
    for key, record in (('composed', False), ('record', True)):
        ctx.log(f'  rate: {rate_hz:g} Hz composed{" + recorder" if record else ""} for '
                f'{duration:g} s, logs in {ctx.work_dir / f"rate_{key}"}')  # fmt: skip
        run = run_rate_benchmark(
            rate_hz, duration, True, [], ctx.work_dir / f'rate_{key}', record=record
        )  # fmt: skip
        result[key] = _without_bag_path(run)
        commands.append(f'smc-stewart bench rate --duration {duration:g}'
                        + (' --record' if record else ''))  # fmt: skip
    return result, commands


def _part_sweep(ctx: Context) -> tuple[Any, list[str]]:
    from smc_stewart.benchmarks.rate import run_rate_sweep

    sizes = ctx.sizes

    def progress(row: dict) -> None:
        verdict = 'holds' if row['rate_holds'] else 'fails'
        ctx.log(f'  sweep: {row["rate_hz"]:g} Hz on time {row["on_time_ratio"]:.4f} -> {verdict}')

    ctx.log(f'  sweep: one process per node, {sizes.sweep_duration_s:g} s per rate, logs in '
            f'{ctx.work_dir / "sweep"}')  # fmt: skip
    result = run_rate_sweep(
        False, [], ctx.work_dir / 'sweep', sizes.sweep_duration_s, sizes.sweep_rates_hz,
        progress=progress,
    )  # fmt: skip
    command = f'smc-stewart bench rate --separate --sweep --duration {sizes.sweep_duration_s:g}'
    if sizes.sweep_rates_hz:
        command += ' (rates ' + ', '.join(f'{r:g}' for r in sizes.sweep_rates_hz) + ' Hz only)'
    return result, [command]


RUNNERS: dict[str, Callable[[Context], tuple[Any, list[str]]]] = {
    'canopen': _part_canopen,
    'tracking': _part_tracking,
    'kinematics': _part_kinematics,
    'recorder': _part_recorder,
    'rate': _part_rate,
    'sweep': _part_sweep,
}


def run_part(name: str, ctx: Context, outputs: Sequence[Path], report_command: str) -> dict:
    """Run one part; its envelope (stamped). Exceptions of the benchmark propagate."""
    started_utc, load0, steal0, t0 = _utc_now(), os.getloadavg(), steal_s(), time.monotonic()
    git = git_state(outputs)
    result, commands = RUNNERS[name](ctx)
    stamp = {
        'measured_utc': started_utc,
        'took_s': time.monotonic() - t0,
        **git,
        'machine': machine(),
        'load_average_start': list(load0),
        'load_average_end': list(os.getloadavg()),
        # CPU time the hypervisor took during the part (s, all cores; rate.steal_s).
        'host_steal_s': steal_s() - steal0,
    }
    return {
        'part': name,
        'schema': SCHEMA,
        'quick': ctx.quick,
        'commands': commands,
        'report_command': report_command,
        'stamp': stamp,
        'result': result,
    }


def write_json(path: Path, envelope: Mapping[str, Any]) -> None:
    """Write ``envelope`` to ``path`` through a temporary file (never half a file)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + '.tmp')
    tmp.write_text(json.dumps(envelope, indent=2) + '\n')
    tmp.replace(path)


def _write_text(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + '.tmp')
    tmp.write_text(text)
    tmp.replace(path)


def load_parts(json_dir: Path, names: Sequence[str] = PARTS) -> dict[str, dict]:
    """The envelopes of ``names`` found in ``json_dir``, in :data:`PARTS` order; ReportError
    naming the file when one is not a report envelope."""
    parts = {}
    for name in PARTS:
        path = json_dir / f'{name}.json'
        if name not in names or not path.is_file():
            continue
        try:
            envelope = json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            raise ReportError(f'{path}: not readable as JSON: {exc}') from exc
        keys = ('part', 'schema', 'stamp', 'result')
        if not isinstance(envelope, dict) or any(k not in envelope for k in keys):
            raise ReportError(f'{path}: not a `bench report` part (keys {", ".join(keys)})')
        if envelope['part'] != name or envelope['schema'] != SCHEMA:
            raise ReportError(
                f'{path}: part {envelope["part"]!r} schema {envelope["schema"]!r}, expected '
                f'{name!r} schema {SCHEMA}'
            )
        parts[name] = envelope
    return parts


def _tracking_plots(parts: Mapping[str, Mapping], plot_dir: Path) -> list[Path]:
    """The PNGs the tracking part drew that are there beside the results file."""
    if 'tracking' not in parts:
        return []
    names = parts['tracking']['result'].get('plots', [])
    return [plot_dir / n for n in names if (plot_dir / n).is_file()]


def render(
    parts: Mapping[str, Mapping], out: Path, json_dir: Path, command: str,
    outputs: Sequence[Path],
) -> str:  # fmt: skip
    """docs/results.md's text for ``parts``."""
    generated = {'rendered_utc': _utc_now(), **git_state(outputs)}
    return md.render_results(
        parts, out=out, json_dir=json_dir, generated=generated, command=command,
        plots=_tracking_plots(parts, out.parent),
    )  # fmt: skip


def write_readme(readme: Path, parts: Mapping[str, Mapping], out: Path, command: str) -> None:
    """Replace the headline between the markers of ``readme`` (MarkerError if missing)."""
    text = readme.read_text()
    link = Path(os.path.relpath(out.resolve(), readme.resolve().parent)).as_posix()
    block = md.render_headline(parts, link, command)
    _write_text(readme, md.replace_between_markers(text, block, str(readme)))


def write_results(path: Path, text: str) -> None:
    _write_text(path, text)


def make_context(quick: bool, plot_dir: Path, log: Callable[[str], None]) -> Context:
    work = Path(tempfile.mkdtemp(prefix='smc_stewart_bench_report_'))
    return Context(QUICK if quick else FULL, quick, plot_dir, work, log)
