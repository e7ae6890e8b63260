"""The node graph over real DDS: setpoint refusal, safe hold on a dead limb, clean shutdown.

Every process is started through the ``ros_processes`` fixture (isolated ROS domain) and
stopped by PID. The graph runs in lockstep, so nothing here depends on the machine's speed;
composed in one process (the default deployment) unless a test needs a node's own process.
"""

import json
import os
import re
import signal
import time
from pathlib import Path

import numpy as np
import pytest
from ros_harness import wait_for

pytestmark = [pytest.mark.ros, pytest.mark.slow]

PROBE = str(Path(__file__).parent / 'ros_scripts' / 'probe.py')
HOME_M = np.array([0.0, 0.0, 0.300])
STALE_LIMIT = 5  # periods, set below for the test graph
# What rcl prints for a line logged once the context is shut down, if it still goes to rosout.
ROSOUT_FAILURE = 'Failed to publish log message to rosout'


def _params(tmp_path, timeout_s: float = 0.1) -> Path:
    path = tmp_path / 'test_graph.yaml'
    path.write_text(
        '/**:\n  ros__parameters:\n'
        '    watchdog:\n'
        f'      stale_limit_periods: {STALE_LIMIT}\n'
        f'    lockstep:\n      timeout_s: {timeout_s}\n'
        '    diagnostics_period_s: 0.2\n'
    )
    return path


def _launch(ros_processes, tmp_path, *extra):
    return ros_processes.python(
        '-m', 'smc_stewart.cli', 'launch', '--lockstep', '--params', str(_params(tmp_path)),
        '--log-dir', str(tmp_path / 'logs'), *extra, name='launch',
    )  # fmt: skip


def _pids(launch) -> dict[str, int]:
    return {m[0]: int(m[1]) for m in re.findall(r'started (\S+) \(pid (\d+)\)', launch.stderr())}


def _probe(ros_processes, *args, timeout=60):
    proc = ros_processes.python(PROBE, *args, name=f'probe_{args[0]}')
    assert proc.wait(timeout) is not None, proc.describe()
    return json.loads(proc.stdout().strip().splitlines()[-1])


def _send(ros_processes, *args, timeout=60):
    proc = ros_processes.python(
        '-m', 'smc_stewart.cli', 'send-pose', *args, '--timeout', '30', name='send_pose'
    )
    rc = proc.wait(timeout)
    return rc, proc.stdout() + proc.stderr()


def _cli(ros_processes, *args, timeout=60):
    """Run one ``smc-stewart`` verb; its exit code and output."""
    proc = ros_processes.python('-m', 'smc_stewart.cli', *args, name=args[0])
    rc = proc.wait(timeout)
    return rc, proc.stdout() + proc.stderr()


@pytest.fixture
def graph(ros_processes, tmp_path):
    launch = _launch(ros_processes, tmp_path)
    ready = _probe(ros_processes, 'running', '90', timeout=120)
    assert ready['ok'], launch.describe()
    return launch


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # A zombie is dead for our purposes (it holds no resources but its table entry).
    try:
        with open(f'/proc/{pid}/stat') as f:
            return f.read().split(')')[-1].split()[0] != 'Z'
    except FileNotFoundError:
        return False


def test_bad_setpoints_are_refused_and_the_platform_stays(graph, ros_processes):
    # A NaN never leaves send-pose (exit 2, test_cli_kinematics); the trajectory's own NaN
    # check is test_motion_planner's.
    cases = [
        (['0', '0', '0.3', '--quat', '0', '0', '0', '2'], 'norm'),
        (['0', '0', '0.3', '0', '0', '0', '--frame', 'world'], "frame_id is 'world'"),
        (['0', '0', '0.3', '0', '0', '0', '--frame', ''], 'frame_id is empty'),
        (['0.05', '0', '0.3', '0', '0', '0'], 'unreachable'),
        (['0', '0', '0.3', '0.5', '0', '0'], 'unreachable'),
    ]
    for args, reason in cases:
        rc, text = _send(ros_processes, *args)
        assert rc == 1, (args, text)
        assert 'rejected' in text and reason in text, (args, text)
    # The unreachable verdict names the limb and the limit.
    rc, text = _send(ros_processes, '0.05', '0', '0.3', '0', '0', '0')
    assert re.search(r'limb \d', text), text
    reference = _probe(ros_processes, 'pose', '/platform/pose_reference')
    measured = _probe(ros_processes, 'pose', '/platform/pose')
    np.testing.assert_allclose(reference['position_m'], HOME_M, atol=1e-12)
    np.testing.assert_allclose(measured['position_m'], HOME_M, atol=5e-7)


def test_valid_setpoint_is_accepted_and_tracked(graph, ros_processes):
    rc, text = _send(ros_processes, '1e-5', '0', '0.3', '0', '0', '0')
    assert rc == 0, text
    assert 'accepted' in text

    def arrived():
        pose = _probe(ros_processes, 'pose', '/platform/pose')
        return abs(pose['position_m'][0] - 1e-5) < 2e-7

    assert wait_for(arrived, 120.0, interval_s=0.5), graph.describe()


def _separate_graph(ros_processes, params: Path) -> dict:
    """The lockstep graph with one process per node, started here rather than by ``launch``
    (which stops the whole graph when one of its processes exits): the bridge first, the
    rest once it waits for them, so every controller comes late (as separate processes,
    seconds to start, always are)."""
    from smc_stewart.launcher import graph_specs

    specs = graph_specs([params], lockstep=True, composed=False)
    bridge = ros_processes.start(specs[0].command(), name='bridge')
    assert wait_for(
        lambda: 'waiting for limb controllers' in bridge.stderr() or not bridge.running(), 60.0
    ), bridge.describe()
    procs = {'bridge': bridge}
    for spec in specs[1:]:
        procs[spec.name] = ros_processes.start(spec.command(), name=spec.name)
    return procs


def _log_time(line_pattern: str, text: str) -> float:
    """The stamp (s, system clock) of the first log line matching ``line_pattern``."""
    found = re.search(r'\[(\d+\.\d+)\] ' + line_pattern, text)
    assert found, text[-4000:]
    return float(found.group(1))


def test_killing_one_controller_holds_every_limb(ros_processes, tmp_path):
    # A timeout long enough to tell the policies apart: a silent limb used to cost it at
    # every tick (STALE_LIMIT + 1 timeouts to the hold); now once.
    timeout_s = 1.0
    graph = _separate_graph(ros_processes, _params(tmp_path, timeout_s))
    bridge_proc = graph['bridge']
    assert _probe(ros_processes, 'running', '90', timeout=120)['ok'], bridge_proc.describe()
    # The clock waited for the controllers (one line), and no tick was advanced past them.
    startup = bridge_proc.stderr()
    assert startup.count('waiting for limb controllers') == 1, startup
    assert 'advancing without them' not in startup, startup
    killed_at = time.time()
    os.kill(graph['limb_controller_3'].pid, signal.SIGKILL)
    hold = _probe(ros_processes, 'wait-hold', '60', timeout=90)
    assert hold['ok'], hold
    bridge = hold['bridge']
    assert bridge['_level'] == 2  # ERROR
    assert 'limb 3' in bridge['_message']
    # Held within the configured periods: limb 3's command is just past the limit; the others
    # are within it (one process per node at 1 kHz on two cores runs late by a few periods
    # when the machine is loaded, but never stale) and the hold names no other limb.
    held_after = re.search(r'limb 3 \((\d+) periods\)', bridge['_message'])
    assert held_after and int(held_after.group(1)) == STALE_LIMIT + 1, bridge['_message']
    ages = json.loads(bridge['command_age_periods'])
    assert max(ages[:2] + ages[3:]) < STALE_LIMIT, ages
    assert not re.search(r'limb [12456] \(', bridge['_message']), bridge['_message']
    assert 3 in json.loads(bridge['lockstep_not_waited_for']), bridge
    # ... and about one timeout after the kill (the wall clock is noisy here: bound loosely).
    log = bridge_proc.stderr()
    held_at = _log_time(r'\[bridge\]: SAFE HOLD: .*limb 3', log)
    assert held_at - killed_at < 5.0, log[-4000:]
    assert re.search(r'no command from limb\(s\) \[3\] within 1 s; advancing without them', log)
    # Every limb holds, not only the dead one: motor currents all zero.
    effort = np.array(hold['effort']).reshape(6, 2)
    assert np.all(effort[:, 0] == 0.0)
    # Re-enable is refused while limb 3 is silent, and says why (the operator verb).
    rc, text = _cli(ros_processes, 'enable')
    assert rc == 1 and text.startswith('refused:') and '[3]' in text, text
    # A new controller for limb 3: still held until the explicit re-enable, which then works
    # and the platform resumes where it stood (bumpless: no jump of the measured pose).
    ros_processes.python(
        '-m', 'smc_stewart.nodes.limb_controller', '--ros-args', '--params-file',
        str(tmp_path / 'test_graph.yaml'), '-p', 'use_sim_time:=true', '-p', 'limb:=3',
        '-r', '__node:=limb_controller_3', name='limb_controller_3_again',
    )  # fmt: skip
    assert wait_for(lambda: _probe(ros_processes, 'enable').get('success'), 90.0, interval_s=1.0)
    assert _probe(ros_processes, 'running', '60', timeout=90)['ok']
    before = np.array(hold['bridge']['pose_position_m'].strip('[]').split(','), dtype=float)
    after = _probe(ros_processes, 'pose', '/platform/pose')['position_m']
    np.testing.assert_allclose(after, before, atol=1e-6)
    rc, text = _send(ros_processes, '1e-5', '0', '0.3', '0', '0', '0')
    assert rc == 0, text
    # Ctrl-C (by PID), bridge first: its last line says so, and no node process complains
    # that its shutdown lines could not go to /rosout (the context was shut down first).
    bridge_proc.stop()
    others = [proc for name, proc in graph.items() if name != 'bridge']
    for proc in others:  # the rest at once, each then waited for
        proc.send(signal.SIGINT)
    for proc in others:
        proc.stop()
    assert 'all limbs held' in bridge_proc.stderr_path.read_text()
    for proc in graph.values():
        assert ROSOUT_FAILURE not in proc.stderr_path.read_text(), proc.name


# The default deployment is the composed one (--composed names it: test_cli.py).
@pytest.mark.parametrize('flags', [['--separate'], []], ids=['processes', 'default'])
def test_launch_stops_every_process_on_sigterm(ros_processes, tmp_path, flags):
    composed = '--separate' not in flags
    launch = _launch(ros_processes, tmp_path, *flags)
    assert _probe(ros_processes, 'running', '90', timeout=120)['ok'], launch.describe()
    pids = _pids(launch)
    assert len(pids) == (1 if composed else 8), launch.stderr()
    launch.send(signal.SIGTERM)
    assert launch.wait(60) == 0, launch.describe()
    assert 'bridge first' in launch.stderr()
    assert wait_for(lambda: not any(_alive(p) for p in pids.values()), 10.0), pids
    log = (tmp_path / 'logs' / ('graph.log' if composed else 'bridge.log')).read_text()
    assert 'all limbs held' in log
    for path in (tmp_path / 'logs').glob('*.log'):
        assert ROSOUT_FAILURE not in path.read_text(), path.name


def test_launch_records_while_it_runs(ros_processes, tmp_path):
    """``launch --record DIR``: the bag is complete when the graph stops, with only the topics
    asked for (the recorder in the container; with ``--separate`` it is the process that
    ``bench rate --record`` starts, tested in test_bench.py)."""
    bag = tmp_path / 'bag'
    launch = _launch(
        ros_processes, tmp_path, '--record', str(bag),
        '--record-topic', '/limbs/state', '--record-topic', '/limb_3/command',
    )  # fmt: skip
    assert _probe(ros_processes, 'running', '90', timeout=120)['ok'], launch.describe()
    assert wait_for(lambda: len(_bag_topics_so_far(tmp_path)) > 0, 30.0), launch.describe()
    launch.send(signal.SIGTERM)
    assert launch.wait(60) == 0, launch.describe()
    contents = _bag_contents(bag)
    assert set(contents) == {'/limbs/state', '/limb_3/command'}, set(contents)
    assert len(contents['/limbs/state']) > 100
    assert len(contents['/limb_3/command']) > 100


def _bag_topics_so_far(tmp_path) -> set[str]:
    """Topics the graph's log says the recorder subscribed to (it logs each one)."""
    logs = tmp_path / 'logs'
    text = ''.join(p.read_text() for p in logs.glob('*.log')) if logs.is_dir() else ''
    return set(re.findall(r'recording (/\S+)', text))


def test_demo_refuses_a_bad_parameter_file(ros_processes, tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('/**:\n  ros__parameters:\n    demo:\n      move_duration_s: -1.0\n')
    proc = ros_processes.python(
        '-m', 'smc_stewart.cli', 'demo', '--out', str(tmp_path / 'out'), '--params', str(bad),
        name='demo',
    )  # fmt: skip
    assert proc.wait(60) == 2, proc.describe()
    assert "'demo.move_duration_s' = -1.0" in proc.stderr()


def _short_scenario(tmp_path) -> Path:
    path = tmp_path / 'short.yaml'
    path.write_text(
        '/**:\n  ros__parameters:\n    demo:\n'
        '      px_targets_m: [5.0e-5]\n      move_duration_s: 0.15\n'
        '      dwell_s: 0.0\n      lead_in_s: 0.05\n      settle_s: 0.05\n'
    )
    return path


def _bag_contents(bag: Path) -> dict[str, list]:
    from smc_stewart.bag.reader import BagReader

    out: dict[str, list] = {}
    for msg in BagReader(bag).messages():
        if msg.topic == '/diagnostics':
            continue  # wall-clock loop statistics, different on every run by design
        out.setdefault(msg.topic, []).append(msg.data)
    return out


def test_lockstep_demo_is_reproducible(ros_processes, tmp_path):
    """Two lockstep runs in one process (the default: intra-process delivery, the recorder in
    the container) record the same data on every topic, and a run with one process per node
    records that same data again: the graph's result depends on neither the run nor the
    deployment."""
    scenario = _short_scenario(tmp_path)
    results = {}
    for run, flags in (('a', []), ('b', []), ('separate', ['--separate'])):
        proc = ros_processes.python(
            '-m', 'smc_stewart.cli', 'demo', '--out', str(tmp_path / run), '--params',
            str(scenario), '--json', *flags, name=f'demo_{run}',
        )  # fmt: skip
        assert proc.wait(600) == 0, proc.describe()
        results[run] = json.loads(proc.stdout())
    assert results['separate']['composed'] is False and results['a']['composed'] is True
    bags = {run: _bag_contents(tmp_path / run / 'bag') for run in results}
    a = bags['a']
    for run in ('b', 'separate'):
        assert set(bags[run]) == set(a), run
        for topic in ('/limbs/state', '/limbs/reference', '/platform/pose',
                      '/sim/platform/pose', '/platform/pose_reference', '/limb_1/command',
                      '/limb_6/command'):  # fmt: skip
            assert len(a[topic]) >= 250, topic
            assert bags[run][topic] == a[topic], f'{topic} differs between runs a and {run}'
        for key in ('platform_rms_error_m', 'limb_rms_error_m'):
            assert results[run][key] == results['a'][key], (run, key)
    # And the run is a real closed loop: a 50 um move tracked to well under a micrometre.
    assert results['a']['platform_max_error_m'] < 1e-6
    assert (tmp_path / 'a' / 'metrics.json').is_file()
    assert (tmp_path / 'a' / 'tracking.png').stat().st_size > 10_000


def test_replaying_the_setpoints_of_a_bag_reruns_the_experiment(ros_processes, tmp_path):
    """Record a demo, then play only its /platform/pose_setpoint into a fresh live graph."""
    demo = ros_processes.python(
        '-m', 'smc_stewart.cli', 'demo', '--out', str(tmp_path / 'demo'), '--params',
        str(_short_scenario(tmp_path)), '--no-plot', name='demo',
    )  # fmt: skip
    assert demo.wait(600) == 0, demo.describe()
    graph = _launch(ros_processes, tmp_path)
    assert _probe(ros_processes, 'running', '90', timeout=120)['ok'], graph.describe()
    player = ros_processes.python(
        '-m', 'smc_stewart.cli', 'play', str(tmp_path / 'demo' / 'bag'), '--topics',
        '/platform/pose_setpoint', '--wait-for-subscribers', name='play',
    )  # fmt: skip
    assert player.wait(120) == 0, player.describe()

    def reached():
        pose = _probe(ros_processes, 'pose', '/platform/pose_reference')
        return abs(pose['position_m'][0] - 5e-5) < 1e-9

    assert wait_for(reached, 180.0, interval_s=1.0), graph.describe()


def test_a_node_that_raises_in_the_composed_graph_stops_alone_and_the_limbs_hold(
    ros_processes, tmp_path
):
    """Composed, one controller's callback raises: that node stops (ERROR naming it), the
    bridge holds every limb at once naming the node, and the other nodes run on."""
    graph = ros_processes.python(
        str(Path(__file__).parent / 'ros_scripts' / 'faulty_graph.py'), '3', '400',
        '--ros-args', '--params-file', str(_params(tmp_path)), '-p', 'use_sim_time:=true',
        name='faulty_graph',
    )  # fmt: skip
    hold = _probe(ros_processes, 'wait-hold', '90', timeout=120)
    assert hold['ok'], graph.describe()
    bridge = hold['bridge']
    assert bridge['_level'] == 2
    assert 'node limb_controller_3 stopped: ValueError: injected fault' in bridge['_message']

    # Every limb holds (the next state reports the hold outputs: zero motor current).
    def held() -> bool:
        effort = _probe(ros_processes, 'wait-hold', '5', timeout=30).get('effort')
        return effort is not None and np.all(np.array(effort).reshape(6, 2)[:, 0] == 0.0)

    assert wait_for(held, 60.0, interval_s=0.5), graph.describe()
    assert graph.running(), graph.describe()
    assert 'callback raised, node limb_controller_3 stopped' in graph.stderr()
    # The bridge still runs (ticks on: lockstep waits, then advances without limb 3).
    tick = int(bridge['tick'])
    assert wait_for(
        lambda: (
            int(_probe(ros_processes, 'running', '0.5', timeout=30)['bridge'].get('tick', 0)) > tick
        ),
        30.0,
        interval_s=0.5,
    ), graph.describe()
    graph.send(signal.SIGINT)
    assert graph.wait(30) == 0, graph.describe()


def test_operator_verbs_hold_enable_and_show_the_status(ros_processes, graph):
    """`smc-stewart hold / enable / status`, the operator's verbs without the ROS tools."""
    rc, text = _cli(ros_processes, 'status', '--wait', '20')
    assert rc == 0, text
    assert re.search(r'^bridge +OK running \(lockstep, 1000 Hz', text, re.M), text
    assert 'lockstep: commands on time' in text, text
    assert len(re.findall(r'^[1-6] +OK +smc_dob_dual +\d', text, re.M)) == 6, text
    rc, text = _cli(ros_processes, 'hold')
    assert rc == 0 and text.startswith('granted: holding: operator'), text
    rc, text = _cli(ros_processes, 'status', '--wait', '20', '--json')
    assert rc == 1, text  # holding
    bridge = json.loads(text[: text.rindex('}') + 1])['bridge']
    assert bridge['values']['state'] == 'holding' and 'operator' in bridge['message'], bridge
    rc, text = _send(ros_processes, '1e-5', '0', '0.3', '0', '0', '0')
    assert rc == 1 and 'hold' in text, text  # a held platform refuses motion
    rc, text = _cli(ros_processes, 'enable')
    assert rc == 0 and text.startswith('granted:'), text
    assert wait_for(lambda: _cli(ros_processes, 'status', '--wait', '20')[0] == 0, 60.0)
    rc, text = _send(ros_processes, '1e-5', '0', '0.3', '0', '0', '0')
    assert rc == 0, text


def test_operator_verbs_say_when_no_bridge_answers(ros_processes):
    rc, text = _cli(ros_processes, 'enable', '--timeout', '1')
    assert rc == 3 and 'no bridge answers /bridge/enable' in text, text
    rc, text = _cli(ros_processes, 'status', '--wait', '1')
    assert rc == 3 and 'bridge      no report' in text, text
