"""Markdown of ``smc-stewart bench report``: docs/results.md and the README's headline table.

Every function here reads only the parts' JSON envelopes (see
:mod:`smc_stewart.benchmarks.report`: ``{"part", "quick", "commands", "report_command",
"stamp", "result"}``), so ``--from-json`` renders the same text as the run that measured them.
A figure is printed once, in one format per kind, so a table can be read back:
:func:`sig` (4 significant digits, fixed point), :func:`ratio` (5 decimals), :func:`sci`
(2 decimals in exponent form), :func:`fixed3` (3 decimals) and integers as they are.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

__all__ = [
    'BEGIN_MARKER',
    'END_MARKER',
    'SECTION_TITLES',
    'MarkerError',
    'render_headline',
    'render_results',
    'replace_between_markers',
    'check_markers',
]

BEGIN_MARKER = '<!-- results:begin -->'
END_MARKER = '<!-- results:end -->'

SECTION_TITLES = {
    'tracking': 'Thesis experiments in simulation',
    'rate': 'Real-time loop, composed graph',
    'sweep': 'One process per node: highest rate',
    'kinematics': 'Kinematics',
    'recorder': 'Recorder throughput',
    'canopen': 'CANopen bus load',
}

# Targets of the headline (docs/control_design.md "The targets of the tracking table",
# docs/realtime.md "Targets").
TARGET_PLATFORM_50UM_NM = '<= 10 nm'
TARGET_OVER_SINGLE = '>= 20x'
TARGET_ON_TIME = '>= 0.999 / 200 us / 500 us'
TARGET_RECORD = '>= 0.999, nothing lost'
TARGET_SEPARATE_HZ = '>= 250 Hz'
TARGET_RECORDER = 'nothing dropped'

DUAL, SINGLE = 'smc_dob_dual', 'smc_dob_single'
CONTROLLER_ORDER = ('smc_dob', 'smc_dob_dual', 'smc_dob_single', 'pid_dual', 'pid_single')
PLATFORM_SCENARIOS = ('platform_px_0.2mm', 'platform_px_0.1mm', 'platform_px_50um')
LIMB_SCENARIOS = ('limb_sigmoid_0.5mm', 'limb_sigmoid_1mm', 'limb_sigmoid_1.5mm')
HEADLINE_SCENARIO = 'platform_px_50um'
FD_LAYOUT = 'fd'  # the default bus of config/canopen.yaml (benchmarks/bus_load.py)


class MarkerError(ValueError):
    """The README lacks the results markers, or has them twice or out of order."""


# ---- number formats (read back by test/test_bench_report.py) ----------------------------


def _missing(value: Any) -> bool:
    return value is None or (isinstance(value, float) and not math.isfinite(value))


def sig(value: float | None, digits: int = 4) -> str:
    """``value`` with ``digits`` significant digits in fixed point; 'n/a' if missing."""
    if _missing(value):
        return 'n/a'
    if value == 0:
        return '0'
    decimals = max(0, digits - 1 - math.floor(math.log10(abs(value))))
    return f'{value:.{decimals}f}'


def ratio(value: float | None) -> str:
    """An on-time or recorded ratio: 5 decimals."""
    return 'n/a' if _missing(value) else f'{value:.5f}'


def sci(value: float | None) -> str:
    """A round-off sized error: exponent form, 2 decimals."""
    return 'n/a' if _missing(value) else f'{value:.2e}'


def fixed3(value: float | None) -> str:
    """Seconds of host steal and similar: 3 decimals."""
    return 'n/a' if _missing(value) else f'{value:.3f}'


def integer(value: float | None) -> str:
    return 'n/a' if _missing(value) else str(int(value))


def yes_no(value: Any) -> str:
    return 'n/a' if value is None else ('yes' if value else 'no')


def nm(value_m: float | None) -> str:
    """Metres as nanometres, 4 significant digits."""
    return 'n/a' if _missing(value_m) else sig(value_m * 1e9)


def table(header: Sequence[str], rows: Iterable[Sequence[str]]) -> list[str]:
    lines = ['| ' + ' | '.join(header) + ' |', '|' + '---|' * len(header)]
    lines += ['| ' + ' | '.join(row) + ' |' for row in rows]
    return lines


def lookup(tree: Mapping[str, Any], dotted: str) -> Any:
    """``tree['a']['b']`` for ``'a.b'``; None where a key is missing."""
    value: Any = tree
    for key in dotted.split('.'):
        if not isinstance(value, Mapping) or key not in value:
            return None
        value = value[key]
    return value


# ---- stamps ------------------------------------------------------------------------------


def commit_text(stamp: Mapping[str, Any]) -> str:
    commit = stamp.get('commit')
    if not commit:
        return 'unknown commit (not a git checkout)'
    return commit[:10] + (' (dirty)' if stamp.get('dirty') else '')


def _day(stamp: Mapping[str, Any]) -> str:
    return str(stamp.get('measured_utc', ''))[:10]


def _load(stamp: Mapping[str, Any]) -> str:
    start, end = stamp.get('load_average_start'), stamp.get('load_average_end')
    if not start or not end:
        return 'n/a'
    return f'{start[0]:.2f} -> {end[0]:.2f}'


def _stamp_line(envelope: Mapping[str, Any]) -> str:
    stamp = envelope['stamp']
    machine = stamp.get('machine', {})
    quick = ' **Quick subset (`--quick`): not the results.**' if envelope.get('quick') else ''
    return (
        f'Measured {stamp.get("measured_utc", "?")} at {commit_text(stamp)} on '
        f'{machine.get("cpu_model", "?")} ({machine.get("cores", "?")} cores), in '
        f'{sig(stamp.get("took_s"), 3)} s; load average (1 min) {_load(stamp)}, host steal '
        f'{fixed3(stamp.get("host_steal_s"))} s.{quick}'
    )


def _commands_line(envelope: Mapping[str, Any]) -> str:
    commands = ' and '.join(f'`{c}`' for c in envelope.get('commands', []))
    return (
        f'Reproduce: {commands}; this section and its JSON: '
        f'`{envelope.get("report_command", "smc-stewart bench report")}`.'
    )


def _section_head(name: str, envelope: Mapping[str, Any]) -> list[str]:
    return [f'## {SECTION_TITLES[name]} (`{name}`)', '', _stamp_line(envelope), '',
            _commands_line(envelope), '']  # fmt: skip


def runs_table(parts: Mapping[str, Mapping[str, Any]]) -> list[str]:
    """One row per part: when, at which commit, on which machine, under which load."""
    rows = []
    for name, envelope in parts.items():
        stamp = envelope['stamp']
        machine = stamp.get('machine', {})
        rows.append((
            f'`{name}`', stamp.get('measured_utc', '?'), sig(stamp.get('took_s'), 3),
            commit_text(stamp), str(machine.get('cpu_model', '?')), integer(machine.get('cores')),
            _load(stamp), fixed3(stamp.get('host_steal_s')), yes_no(envelope.get('quick')),
        ))  # fmt: skip
    header = ('part', 'measured (UTC)', 'took (s)', 'commit', 'CPU model', 'cores',
              'load average (1 min) start -> end', 'host steal (s)', 'quick')  # fmt: skip
    return table(header, rows)


# ---- sections ----------------------------------------------------------------------------


def _tracking_by(result: Sequence[Mapping[str, Any]]) -> dict[tuple[str, str], Mapping]:
    return {(r['scenario'], r['controller']): r for r in result}


def _single_over_dual(by: Mapping, scenario: str) -> float | None:
    dual, single = by.get((scenario, DUAL)), by.get((scenario, SINGLE))
    if dual is None or single is None or not dual['rms_error_m']:
        return None
    return single['rms_error_m'] / dual['rms_error_m']


def tracking_section(envelope: Mapping[str, Any], plot_links: Sequence[str]) -> list[str]:
    result = envelope['result']['rows']
    by = _tracking_by(result)
    scenarios = list(dict.fromkeys(r['scenario'] for r in result))
    present = {r['controller'] for r in result}
    controllers = [c for c in CONTROLLER_ORDER if c in present]
    controllers += sorted(present - set(controllers))
    lines = _section_head('tracking', envelope)
    lines += [
        'Simulated at rate_hz with one period of transport delay; errors on the true '
        'positions (`error_of` in the JSON). The last column is the single stage over the '
        'dual stage (`smc_dob_single` / `smc_dob_dual`).',
        '',
    ]
    for title, key, extra in (('RMS error (nm)', 'rms_error_m', True),
                              ('Max error (nm)', 'max_error_m', False)):  # fmt: skip
        rows = []
        for scenario in scenarios:
            cells = [scenario]
            cells += [nm(by[scenario, c][key]) if (scenario, c) in by else '' for c in controllers]
            if extra:
                factor = _single_over_dual(by, scenario)
                cells.append('' if factor is None else sig(factor))
            rows.append(cells)
        header = ['scenario', *controllers] + (['single / dual'] if extra else [])
        lines += [f'### {title}', '', *table(header, rows), '']
    if plot_links:
        lines += ['Every row\'s error over time (RMS over 20 ms windows, log scale; the move '
                  'shaded):', '']  # fmt: skip
        lines += [f'![{Path(link).stem}]({link})' for link in plot_links]
        lines.append('')
    return lines


RATE_ROWS: tuple[tuple[str, str, Callable[[Any], str]], ...] = (
    ('loop rate (Hz)', 'rate_hz', sig),
    ('window (s)', 'duration_s', sig),
    ('on time: periods whose six commands arrived in time', 'on_time_ratio', ratio),
    ('ticks that ran held', 'held_ratio', ratio),
    ('ticks in the window', 'ticks', integer),
    ('ticks late (a command missing at the tick)', 'late_ticks', integer),
    ('periods missed', 'missed_ticks', integer),
    ('period jitter p99 (us)', 'period_jitter_p99_us', sig),
    ('command latency p50 (us)', 'command_latency_p50_us', sig),
    ('command latency p99 (us)', 'command_latency_p99_us', sig),
    ('CPU per tick (us)', 'cpu_per_tick_us', sig),
    ('graph process CPU (cores)', 'cpu_share.graph', sig),
    ('recorder process CPU (cores)', 'cpu_share.recorder', sig),
    ('host steal in the window (s, all cores)', 'host_steal_s', fixed3),
    ('rate holds (>= 0.999 on time, nothing held)', 'rate_holds', yes_no),
    ('messages in the bag (per-tick topics)', 'recorder.messages', integer),
    ('messages lost (sequence gaps)', 'recorder.dropped', integer),
)
RATE_RUNS = (('composed', 'composed'), ('record', 'composed + `smc-stewart record`'))


def rate_section(envelope: Mapping[str, Any]) -> list[str]:
    result = envelope['result']
    runs = [(key, title) for key, title in RATE_RUNS if key in result]
    rows = []
    for figure, key, fmt in RATE_ROWS:
        values = [lookup(result[run], key) for run, _ in runs]
        if all(v is None for v in values):
            continue
        rows.append([figure, f'`{key}`', *('' if v is None else fmt(v) for v in values)])
    lines = _section_head('rate', envelope)
    lines += [
        'The full graph in real time (bridge, trajectory, six limb controllers in one process, '
        'intra-process delivery); the second run also records every topic in a process of its '
        'own. The on-time figures are set by the host as much as by the graph where the '
        'hypervisor steals CPU (docs/realtime.md).',
        '',
        *table(['figure', 'JSON key', *(title for _, title in runs)], rows),
        '',
    ]
    return lines


SWEEP_COLUMNS: tuple[tuple[str, str, Callable[[Any], str]], ...] = (
    ('rate (Hz)', 'rate_hz', sig),
    ('on time', 'on_time_ratio', ratio),
    ('held', 'held_ratio', ratio),
    ('jitter p99 (us)', 'period_jitter_p99_us', sig),
    ('latency p50 (us)', 'command_latency_p50_us', sig),
    ('latency p99 (us)', 'command_latency_p99_us', sig),
    ('host steal (s)', 'host_steal_s', fixed3),
    ('host stalled', 'host_stalled', yes_no),
    ('holds', 'rate_holds', yes_no),
)


def sweep_section(envelope: Mapping[str, Any]) -> list[str]:
    result = envelope['result']
    rows = [[fmt(row.get(key)) for _, key, fmt in SWEEP_COLUMNS] for row in result['rows']]
    lines = _section_head('sweep', envelope)
    lines += [
        'One process per node, each rate with gains synthesized for it; a rate holds with '
        'on time >= 0.999 and nothing held. A failed window in which the host took more than '
        '1 % of the CPU is run again and marked host stalled.',
        '',
        *table([title for title, _, _ in SWEEP_COLUMNS], rows),
        '',
        f'Highest rate holding: {sig(result.get("highest_rate_hz"))} Hz.',
        '',
    ]
    return lines


KINEMATICS_ROWS: tuple[tuple[str, str, Callable[[Any], str]], ...] = (
    ('IK->FK round trip: poses (+/-10 mm, +/-3 deg)', 'round_trip.poses', integer),
    ('round trip: worst position error (m)', 'round_trip.max_position_error_m', sci),
    ('round trip: worst orientation error (rad)', 'round_trip.max_orientation_error_rad', sci),
    ('FK iterations from home, max', 'round_trip.max_iterations_from_home', integer),
    ('FK iterations from the previous sample, max',
     'tracking.max_iterations_from_previous_sample', integer),
    ('the same at 10x the motion limits, max',
     'tracking.max_iterations_from_previous_sample_at_10x_limits', integer),
    ('IK batch: poses', 'ik_batch.poses', integer),
    ('IK batch incl. the reachability verdict (CPU s)', 'ik_batch.cpu_seconds_with_verdict', sig),
    ('IK batch, lengths only (CPU s)', 'ik_batch.cpu_seconds_lengths_only', sig),
    ('one call: inverse_kinematics with verdict (CPU us)', 'per_call_cpu_us.inverse_kinematics',
     sig),
    ('one call: limb_lengths (CPU us)', 'per_call_cpu_us.limb_lengths', sig),
    ('one call: FK from the previous sample, worst tick (CPU us)',
     'per_call_cpu_us.forward_kinematics_from_previous_sample', sig),
    ('FK per tick, mean over the tracking chain (CPU us)',
     'per_call_cpu_us.forward_kinematics_tracking_loop_mean', sig),
    ('one call: FK from the previous sample, worst tick, compiled (the graph\'s path, CPU us)',
     'per_call_cpu_us.forward_kinematics_compiled_from_previous_sample', sig),
)  # fmt: skip


def _keyed_rows(result, spec) -> list[list[str]]:
    return [[figure, f'`{key}`', fmt(lookup(result, key))] for figure, key, fmt in spec
            if lookup(result, key) is not None]  # fmt: skip


def kinematics_section(envelope: Mapping[str, Any]) -> list[str]:
    lines = _section_head('kinematics', envelope)
    lines += [
        'Costs are CPU time (medians of the timing runs), so a busy machine inflates them '
        'less than wall time; accuracies and iteration counts are exact maxima.',
        '',
        *table(['figure', 'JSON key', 'value'], _keyed_rows(envelope['result'], KINEMATICS_ROWS)),
        '',
    ]
    return lines


RECORDER_ROWS: tuple[tuple[str, str, Callable[[Any], str]], ...] = (
    ('publish rate (Hz)', 'rate_hz', sig),
    ('window (s)', 'duration_s', sig),
    ('compression', 'compression', str),
    ('messages recorded per s', 'messages_per_s', sig),
    ('messages published per s', 'published_per_s', sig),
    ('payload (MB/s)', 'payload_mb_per_s', sig),
    ('on disk (MB/s)', 'file_mb_per_s', sig),
    ('recorder CPU (cores)', 'recorder_cpu_share', sig),
    ('publisher CPU (cores)', 'publisher_cpu_share', sig),
    ('recorded / published (sequence numbers)', 'recorded_ratio', ratio),
    ('messages lost', 'dropped', integer),
)


def recorder_section(envelope: Mapping[str, Any]) -> list[str]:
    lines = _section_head('recorder', envelope)
    lines += [
        "The 1 kHz graph's load (8 JointState and 2 PoseStamped topics at the rate, "
        'DiagnosticArray at 10 Hz) from one process, `smc-stewart record` (all topics) in '
        'another.',
        '',
        *table(['figure', 'JSON key', 'value'], _keyed_rows(envelope['result'], RECORDER_ROWS)),
        '',
    ]
    return lines


def canopen_section(envelope: Mapping[str, Any]) -> list[str]:
    result = envelope['result']
    rate_hz = result['rate_hz']
    rows = []
    limit = None
    for row in result['layouts']:
        limit = row['max_utilisation']
        rows.append([row['bus'], integer(row['frames_per_cycle']), sig(row['cycle_time_us']),
                     sig(row['utilisation_at_rate']), sig(row['max_rate_hz'])])  # fmt: skip
    share = f'{100 * limit:g} %' if limit is not None else 'the limit'
    lines = _section_head('canopen', envelope)
    lines += [
        'Worst-case bus time of one cycle (SYNC and every PDO, stuff bits included) of the '
        'layout of config/canopen.yaml, computed as the back-end computes it when it starts '
        '(it refuses a rate over the limit); not a measurement.',
        '',
        *table(
            [
                'bus',
                'frames per cycle',
                'worst-case cycle (us)',
                f'bus load at {sig(rate_hz)} Hz',
                f'highest rate, {share} of the bus (Hz)',
            ],
            rows,
        ),  # fmt: skip
        '',
    ]
    return lines


# ---- the documents -----------------------------------------------------------------------


def _relative(path: Path, start: Path) -> str:
    return Path(os.path.relpath(Path(path).resolve(), Path(start).resolve())).as_posix()


def _missing_section(name: str, json_dir: Path, envelope_quick: bool) -> list[str]:
    how = f'`smc-stewart bench report --only {name}`'
    why = ' (not in the `--quick` subset)' if envelope_quick and name == 'sweep' else ''
    return [f'## {SECTION_TITLES[name]} (`{name}`)', '',
            f'Not measured{why}: no `{name}.json` in `{json_dir}`; {how} runs it.', '']  # fmt: skip


def render_results(
    parts: Mapping[str, Mapping[str, Any]],
    *,
    out: Path,
    json_dir: Path,
    generated: Mapping[str, Any],
    command: str,
    plots: Sequence[Path] = (),
) -> str:
    """docs/results.md: the header saying it is generated, the runs, the headline table and
    one section per part (``parts``: name -> envelope, in report order; sections of absent
    parts say how to measure them). ``generated``: the stamp of this rendering (UTC time,
    commit); ``command`` the one that wrote it; ``plots`` the tracking PNGs beside ``out``."""
    quick = any(envelope.get('quick') for envelope in parts.values())
    json_link = _relative(json_dir, out.parent)
    lines = [
        '<!-- Generated by `smc-stewart bench report`: do not edit by hand. -->',
        '',
        '# Results',
        '',
        f'Generated by `{command}` from the JSON in [`{json_link}/`]({json_link}/); **do not '
        'edit this file by hand**: run the command again, or `smc-stewart bench report '
        f'--from-json {json_dir} --out {out}` to render it from the JSON without measuring '
        "(the README's headline table: `--readme README.md`).",
        '',
        f'Rendered {generated.get("rendered_utc", "?")} at {commit_text(generated)}. Each part '
        'below was measured when and where its stamp says; accuracy figures are simulated and '
        'do not depend on the machine, the real-time figures do.',
        '',
    ]
    if quick:
        lines += ['**Parts marked quick come from `--quick`, a small subset for the tests: '
                  'their figures are not the results.**', '']  # fmt: skip
    lines += ['## Runs', '', *runs_table(parts), '']
    lines += ['## Headline', '', *headline_table(parts), '']
    plot_links = [_relative(p, out.parent) for p in plots]
    renderers = {
        'tracking': lambda e: tracking_section(e, plot_links),
        'rate': rate_section,
        'sweep': sweep_section,
        'kinematics': kinematics_section,
        'recorder': recorder_section,
        'canopen': canopen_section,
    }
    for name in SECTION_TITLES:
        if name in parts:
            lines += renderers[name](parts[name])
        else:
            lines += _missing_section(name, json_dir, quick)
    return '\n'.join(lines).rstrip('\n') + '\n'


def headline_rows(parts: Mapping[str, Mapping[str, Any]]) -> list[list[str]]:
    """(figure, measured, target, command) rows of the headline, from the parts present."""
    rows: list[list[str]] = []

    def command(name: str, index: int = 0) -> str:
        commands = parts[name].get('commands', [])
        return f'`{commands[index]}`' if len(commands) > index else ''

    if 'tracking' in parts:
        by = _tracking_by(parts['tracking']['result']['rows'])
        dual = by.get((HEADLINE_SCENARIO, DUAL))
        single = by.get((HEADLINE_SCENARIO, SINGLE))
        if dual is not None:
            rows.append([f'{HEADLINE_SCENARIO}, dual stage: platform RMS',
                         f'{nm(dual["rms_error_m"])} nm', TARGET_PLATFORM_50UM_NM,
                         command('tracking')])  # fmt: skip
        factor = _single_over_dual(by, HEADLINE_SCENARIO)
        if factor is not None and single is not None:
            rows.append(['... over single stage (smc_dob_single / smc_dob_dual)',
                         f'{sig(factor)}x ({nm(single["rms_error_m"])} / '
                         f'{nm(dual["rms_error_m"])} nm)', TARGET_OVER_SINGLE, ''])  # fmt: skip
        for label, scenarios in (('platform p_x 0.2 mm / 0.1 mm / 50 um', PLATFORM_SCENARIOS),
                                 ('limb sigmoids 0.5 / 1 / 1.5 mm', LIMB_SCENARIOS)):  # fmt: skip
            if all((s, DUAL) in by for s in scenarios):
                values = ' / '.join(nm(by[s, DUAL]['rms_error_m']) for s in scenarios)
                rows.append([f'{label}, dual stage RMS', f'{values} nm', '', ''])
    if 'rate' in parts:
        result = parts['rate']['result']
        composed = result.get('composed')
        if composed is not None:
            rows.append([
                f'composed {sig(composed["rate_hz"])} Hz: on time / jitter p99 / latency p99',
                f'{ratio(composed["on_time_ratio"])} / '
                f'{sig(composed["period_jitter_p99_us"])} us / '
                f'{sig(composed["command_latency_p99_us"])} us (held '
                f'{ratio(composed["held_ratio"])}, host steal {fixed3(composed["host_steal_s"])} '
                f's in {sig(composed["duration_s"])} s)',
                TARGET_ON_TIME, command('rate', 0),
            ])  # fmt: skip
        record = result.get('record')
        if record is not None:
            recorder = record.get('recorder', {})
            rows.append([
                'the same + `smc-stewart record` in its own process: on time, lost',
                f'{ratio(record["on_time_ratio"])}, {integer(recorder.get("dropped"))} of '
                f'{integer(recorder.get("expected"))} messages lost',
                TARGET_RECORD, command('rate', 1),
            ])  # fmt: skip
    if 'sweep' in parts:
        rows.append(['one process per node: highest rate holding 0.999',
                     f'{sig(parts["sweep"]["result"]["highest_rate_hz"])} Hz',
                     TARGET_SEPARATE_HZ, command('sweep')])  # fmt: skip
    if 'kinematics' in parts:
        calls = parts['kinematics']['result']['per_call_cpu_us']
        rows.append(['one call: IK with verdict / limb lengths / FK per tick / FK compiled (CPU)',
                     f'{sig(calls["inverse_kinematics"])} / {sig(calls["limb_lengths"])} / '
                     f'{sig(calls["forward_kinematics_tracking_loop_mean"])} / '
                     f'{sig(calls["forward_kinematics_compiled_from_previous_sample"])} us', '',
                     command('kinematics')])  # fmt: skip
    if 'recorder' in parts:
        rec = parts['recorder']['result']
        rows.append([f'recorder at the {sig(rec["rate_hz"])} Hz graph\'s load: messages/s, lost',
                     f'{sig(rec["messages_per_s"])}/s, {integer(rec["dropped"])} of '
                     f'{integer(rec.get("expected"))} lost', TARGET_RECORDER,
                     command('recorder')])  # fmt: skip
    if 'canopen' in parts:
        fd = next((r for r in parts['canopen']['result']['layouts'] if r['layout'] == FD_LAYOUT),
                  None)  # fmt: skip
        if fd is not None:
            rows.append([f'CANopen, {fd["bus"]}: worst-case cycle, highest rate',
                         f'{sig(fd["cycle_time_us"])} us, {sig(fd["max_rate_hz"])} Hz', '',
                         command('canopen')])  # fmt: skip
    return rows


def headline_table(parts: Mapping[str, Mapping[str, Any]]) -> list[str]:
    return table(('figure', 'measured', 'target', 'command'), headline_rows(parts))


def render_headline(parts: Mapping[str, Mapping[str, Any]], results_link: str, command: str) -> str:
    """The README's short table and one line naming when, where and with what it was
    measured, linking ``results_link`` (docs/results.md relative to the README)."""
    stamps = [envelope['stamp'] for envelope in parts.values()]
    days = sorted({_day(s) for s in stamps if _day(s)})
    when = days[0] if len(days) == 1 else (f'{days[0]} to {days[-1]}' if days else '?')
    commits = sorted({commit_text(s) for s in stamps})
    machines = sorted({
        f'{s.get("machine", {}).get("cpu_model", "?")}, {s.get("machine", {}).get("cores", "?")} '
        'cores' for s in stamps
    })  # fmt: skip
    quick = [name for name, envelope in parts.items() if envelope.get('quick')]
    lines = [
        f'<!-- Generated by `{command}`: do not edit between the results markers by hand. -->',
        '',
        *headline_table(parts),
        '',
        f'Measured {when} at {", ".join(commits)} on {"; ".join(machines)}. Every figure with '
        f'its machine, load and command: [{results_link}]({results_link}) (generated by '
        '`smc-stewart bench report`).',
    ]
    if quick:
        lines += ['', f'**Quick subset (`--quick`) for {", ".join(quick)}: not the results.**']
    return '\n'.join(lines)


def check_markers(text: str, name: str = 'README') -> tuple[int, int]:
    """Offsets of the end of the begin marker and the start of the end marker in ``text``;
    :class:`MarkerError` unless each occurs exactly once, begin before end."""
    how = (f'put the lines {BEGIN_MARKER} and {END_MARKER} around the results table in '
           f'{name} first; nothing outside them is changed')  # fmt: skip
    for marker in (BEGIN_MARKER, END_MARKER):
        count = text.count(marker)
        if count != 1:
            found = 'is missing' if count == 0 else f'occurs {count} times'
            raise MarkerError(f'{name}: the marker {marker} {found}: {how}')
    begin = text.index(BEGIN_MARKER) + len(BEGIN_MARKER)
    end = text.index(END_MARKER)
    if end < begin:
        raise MarkerError(f'{name}: {END_MARKER} comes before {BEGIN_MARKER}: {how}')
    return begin, end


def replace_between_markers(text: str, block: str, name: str = 'README') -> str:
    """``text`` with everything between the markers replaced by ``block`` (on lines of its
    own); the markers and everything outside them are kept byte for byte."""
    begin, end = check_markers(text, name)
    return text[:begin] + '\n' + block.strip('\n') + '\n' + text[end:]
