"""Recorder throughput under the 1 kHz graph's load: messages/s, MB/s and CPU share.

One process publishes what the running graph publishes (ARCHITECTURE.md section 2) at
``rate_hz`` (default 1000 Hz): 8 JointState topics (``/limbs/reference``, ``/limbs/state``,
``/limb_<i>/command`` x 6), 2 PoseStamped (``/platform/pose_reference``, ``/platform/pose``)
and ``/diagnostics`` (DiagnosticArray) at 10 Hz. Another process runs ``smc-stewart record``
(all topics). Over a measuring window of ``duration_s``, once the recorder has subscribed to
every topic, :func:`run_recorder_benchmark` reads the recorder's CPU time from
``/proc/<pid>/stat`` and afterwards counts the messages the bag holds in that window.

The result (``smc-stewart bench recorder`` prints it as JSON): ``messages_per_s`` and
``payload_mb_per_s`` (recorded, in the window), ``file_mb_per_s`` (bag bytes on disk per
second of recording), ``recorder_cpu_share`` (CPU seconds per wall second: 1.0 = one core
busy), ``published_per_s`` (what the publisher sent in the window), and ``recorded_ratio`` /
``dropped`` over the whole recording, from gaps in the publishers' sequence numbers.

Both processes inherit the environment's ROS domain (``domain_id`` overrides it) with
discovery restricted to this host. The publisher is this module run as
``python -m smc_stewart.benchmarks.recorder --publish RATE_HZ``.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

from smc_stewart import interfaces as names

__all__ = ['run_recorder_benchmark']

JOINT_TOPICS = [names.LIMBS_REFERENCE, names.LIMBS_STATE,
                *(names.command_topic(i) for i in names.LIMB_NUMBERS)]  # fmt: skip
POSE_TOPICS = [names.POSE_REFERENCE, names.POSE_MEASURED]
DIAGNOSTICS_EVERY = 100  # ticks: 10 Hz at 1 kHz
MB = 1e6
SUBSCRIBE_TIMEOUT_S = 60.0  # until the recorder has subscribed to every topic
SETTLE_S = 1.0  # after subscribing, before the window: queues settle
DRAIN_S = 0.5  # after the window: its last messages reach the recorder
STOP_TIMEOUT_S = 60.0  # for each process to exit after SIGINT


def publish(rate_hz: float) -> int:
    """Child process: publish the graph's topics until SIGINT; print the counts as JSON.

    SIGUSR1 marks the start of the parent's window, SIGUSR2 its end.
    """
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from geometry_msgs.msg import PoseStamped
    from rclpy.executors import ExternalShutdownException
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    rclpy.init()
    node = Node('bench_graph_load')
    joints = {t: node.create_publisher(JointState, t, 10) for t in JOINT_TOPICS}
    poses = {t: node.create_publisher(PoseStamped, t, 10) for t in POSE_TOPICS}
    diagnostics = node.create_publisher(DiagnosticArray, names.DIAGNOSTICS, 10)
    joint_names = {
        names.LIMBS_REFERENCE: names.REFERENCE_JOINTS,
        names.LIMBS_STATE: names.STATE_JOINTS,
        **{names.command_topic(i): names.command_joints(i) for i in names.LIMB_NUMBERS},
    }
    sent = {'ticks': 0, 'messages': 0, 'window_start': None, 'window_messages': 0}

    def tick() -> None:
        sent['ticks'] += 1
        stamp = node.get_clock().now().to_msg()
        for topic, pub in joints.items():
            msg = JointState()
            msg.header.stamp = stamp
            msg.name = joint_names[topic]
            msg.position = [1e-6 * sent['ticks']] * len(joint_names[topic])
            msg.velocity = [0.0] * len(joint_names[topic])
            pub.publish(msg)
        for pub in poses.values():
            msg = PoseStamped()
            msg.header.stamp = stamp
            msg.header.frame_id = names.BASE_FRAME
            msg.pose.position.z = 0.3
            msg.pose.orientation.w = 1.0
            pub.publish(msg)
        sent['messages'] += len(joints) + len(poses)
        if sent['ticks'] % DIAGNOSTICS_EVERY == 0:
            status = DiagnosticStatus(name='bench', message='ok', hardware_id='sim')
            status.values = [KeyValue(key='tick', value=str(sent['ticks']))]
            diagnostics.publish(DiagnosticArray(header=msg.header, status=[status]))
            sent['messages'] += 1

    def mark(_signum, _frame) -> None:  # SIGUSR1: the parent starts its window now
        sent['window_start'] = sent['messages']

    def mark_end(_signum, _frame) -> None:  # SIGUSR2: the window ends now
        sent['window_messages'] = sent['messages'] - (sent['window_start'] or 0)

    signal.signal(signal.SIGUSR1, mark)
    signal.signal(signal.SIGUSR2, mark_end)
    # A load generator, not a control node: keep the average rate exact by publishing every
    # tick that is due (rclpy timers at 1 kHz fall behind in Python), sleeping in between.
    period_s = 1.0 / rate_hz
    start = time.monotonic()
    try:
        while rclpy.ok():
            due = int((time.monotonic() - start) / period_s)
            while sent['ticks'] < due:
                tick()
            rclpy.spin_once(node, timeout_sec=0.0)
            time.sleep(max(0.0, start + (sent['ticks'] + 1) * period_s - time.monotonic()))
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        print(json.dumps(sent), flush=True)
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def _cpu_s(pid: int) -> float:
    """utime + stime of a process [s] from /proc/<pid>/stat."""
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    ticks = int(fields[11]) + int(fields[12])  # utime, stime (fields 14, 15 of stat(5))
    return ticks / os.sysconf('SC_CLK_TCK')


def _wait_for(predicate, timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.05)
    return predicate()


def run_recorder_benchmark(
    duration_s: float = 10.0,
    rate_hz: float = 1000.0,
    compression: str = 'zstd',
    work_dir: Path | None = None,
    domain_id: int | None = None,
    progress: Callable[[str], None] | None = None,
) -> dict:
    """Publish the graph's load, record it, and measure the window (module docstring).

    ``work_dir`` (default a new temporary directory) receives the bag and both logs.
    Raises RuntimeError when the recorder does not subscribe to every topic in time.
    """
    if not duration_s > 0 or not rate_hz > 0:
        raise ValueError(f'duration {duration_s:g} s, rate {rate_hz:g} Hz: must be positive')
    say = progress or (lambda _text: None)
    env = dict(os.environ)
    if domain_id is not None:
        env['ROS_DOMAIN_ID'] = str(domain_id)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env.setdefault('AMENT_PREFIX_PATH', sys.prefix)
    work = Path(tempfile.mkdtemp(prefix='bench_recorder_') if work_dir is None else work_dir)
    work.mkdir(parents=True, exist_ok=True)
    bag = work / 'bag'
    if bag.exists():
        raise RuntimeError(f'{bag} exists: give an empty work directory')
    logs = {name: open(work / f'{name}.log', 'w+') for name in ('pub', 'rec')}  # noqa: SIM115
    say(f'publisher and recorder starting, bag and logs in {work}')
    pub = subprocess.Popen(
        [sys.executable, '-m', 'smc_stewart.benchmarks.recorder', '--publish', str(rate_hz)],
        env=env,
        stdout=subprocess.PIPE,
        stderr=logs['pub'],
        text=True,
    )
    rec = subprocess.Popen(
        [sys.executable, '-m', 'smc_stewart.cli', 'record', str(bag),
         '--compression', compression],
        env=env,
        stdout=logs['rec'],
        stderr=subprocess.STDOUT,
        text=True,
    )  # fmt: skip
    try:
        topics = [*JOINT_TOPICS, *POSE_TOPICS, names.DIAGNOSTICS]

        def subscribed() -> bool:
            logs['rec'].seek(0)
            text = logs['rec'].read()
            return all(f'recording {t} [' in text for t in topics)

        if not _wait_for(subscribed, SUBSCRIBE_TIMEOUT_S):
            raise RuntimeError(f'recorder did not subscribe to every topic; log in {work}')
        time.sleep(SETTLE_S)
        say(f'measuring {duration_s:g} s')
        cpu0, t0_ns, wall0 = _cpu_s(rec.pid), time.time_ns(), time.monotonic()
        pub_cpu0 = _cpu_s(pub.pid)
        pub.send_signal(signal.SIGUSR1)
        time.sleep(duration_s)
        pub.send_signal(signal.SIGUSR2)
        cpu1, t1_ns, wall1 = _cpu_s(rec.pid), time.time_ns(), time.monotonic()
        pub_cpu1 = _cpu_s(pub.pid)
        time.sleep(DRAIN_S)
        rec.send_signal(signal.SIGINT)
        rec.wait(STOP_TIMEOUT_S)
        pub.send_signal(signal.SIGINT)
        out, _ = pub.communicate(timeout=STOP_TIMEOUT_S)
        sent = json.loads(out.strip().splitlines()[-1])
    finally:
        for proc in (rec, pub):
            if proc.poll() is None:
                proc.kill()
                proc.wait()
        for log in logs.values():
            log.close()
    from smc_stewart.bag.losses import sequence_losses
    from smc_stewart.bag.reader import BagReader

    reader = BagReader(bag)
    count = 0
    payload = 0
    for message in reader.messages(start_ns=t0_ns, end_ns=t1_ns):
        count += 1
        payload += len(message.data)
    # Losses from the publishers' sequence numbers (stored per message): a gap is a drop.
    losses = sequence_losses(bag)
    expected, recorded = losses['expected'], losses['messages']
    window_s = wall1 - wall0
    file_bytes = sum(p.stat().st_size for p in reader.files)
    return {
        'rate_hz': float(rate_hz),
        'duration_s': round(window_s, 3),
        'compression': compression,
        'messages_per_s': round(count / window_s, 1),
        'payload_mb_per_s': round(payload / window_s / MB, 3),
        'file_mb_per_s': round(file_bytes / (reader.duration_ns / 1e9) / MB, 3),
        'recorder_cpu_share': round((cpu1 - cpu0) / window_s, 3),
        'publisher_cpu_share': round((pub_cpu1 - pub_cpu0) / window_s, 3),
        'published_per_s': round(sent['window_messages'] / window_s, 1),
        'recorded_ratio': round(recorded / max(1, expected), 5),
        'expected': expected,
        'dropped': expected - recorded,
        'cpu_count': os.cpu_count(),
    }


if __name__ == '__main__':  # the publisher child of run_recorder_benchmark
    if sys.argv[1:2] != ['--publish'] or len(sys.argv) != 3:
        sys.exit('usage: python -m smc_stewart.benchmarks.recorder --publish RATE_HZ '
                 '(started by `smc-stewart bench recorder`)')  # fmt: skip
    sys.exit(publish(float(sys.argv[2])))
