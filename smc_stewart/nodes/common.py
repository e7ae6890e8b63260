"""What every node shares: parameters from the config defaults, the main() shape, diagnostics.

Parameters: each node declares every key of its default files (``config/*.yaml``) with that
value as the default, so ``--ros-args --params-file F`` / ``-p key:=value`` override exactly
the keys the defaults name, ``ros2 param list`` shows them all, and the same core
``from_params`` validation runs whether the values came from a file, the command line or the
defaults. Types are dynamic so ``rate_hz:=500`` (an integer) is accepted where the default is
a double; core validators do the type checks and name key and value.
"""

from __future__ import annotations

import contextlib
import faulthandler
import os
import signal
import sys
import threading
from collections.abc import Callable, Iterable, Sequence

import rclpy
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.logging import get_logger
from rclpy.node import Node
from rclpy.time_source import TimeSource

from smc_stewart.core.params import ConfigError, load_params
from smc_stewart.interfaces import CLOCK
from smc_stewart.nodes import intra_process
from smc_stewart.nodes.tick_executor import set_polled, take_pending

# Parameters that may change while the node runs; everything else is fixed at start because
# it sizes or parametrises core objects (a live change would be silently ignored otherwise).
RUNTIME_PARAMETERS: frozenset[str] = frozenset()


class GraphNode(Node):
    """A node of this package: an rclpy ``Node`` whose publishers and subscriptions join the
    process's intra-process delivery when the composed container installed it
    (:mod:`smc_stewart.nodes.intra_process`), as rclcpp nodes with
    ``use_intra_process_comms`` do. Without it (one node per process) it is a plain Node.
    """

    def create_publisher(self, msg_type, topic, qos_profile, **kwargs):
        publisher = super().create_publisher(msg_type, topic, qos_profile, **kwargs)
        manager = intra_process.manager_for(self.context)
        return publisher if manager is None else manager.add_publisher(publisher)

    def create_subscription(self, msg_type, topic, callback, qos_profile, **kwargs):
        subscription = super().create_subscription(msg_type, topic, callback, qos_profile, **kwargs)
        manager = intra_process.manager_for(self.context)
        if manager is not None:
            manager.add_subscription(self, subscription)
            if isinstance(getattr(callback, '__self__', None), TimeSource):
                # The node's own /clock subscription (use_sim_time): composed, the clock is
                # set when it is read (get_clock), not for every tick's /clock in every node.
                self._time_source_subscription = subscription
                set_polled(subscription)
        return subscription

    def get_logger(self):
        """The node's logger; once the context is shut down, its child ``<name>.shutdown``.

        A stop signal shuts the context down from rclpy's handler before ``run_nodes``'
        ``on_shutdown`` runs (the bridge's safe hold, the recorder's bag), and rclpy then
        leaves ``/rosout`` logging on with the node's rosout publisher in the dead context:
        every line logged under the node's name also printed "Failed to publish log message
        to rosout: publisher's context is invalid". A child name has no rosout publisher of
        its own, so its lines go to the console and the log file only, as they can.
        """
        logger = super().get_logger()
        if self.context.ok():
            return logger
        offline = getattr(self, '_offline_logger', None)
        if offline is None:
            offline = get_logger(f'{logger.name}.shutdown')
            self._offline_logger = offline
        return offline

    def get_clock(self):
        """The node's clock; composed under ``use_sim_time``, first set to the newest
        ``/clock`` handed over in the process."""
        subscription = getattr(self, '_time_source_subscription', None)
        if subscription is not None:
            take_pending(subscription)
        return super().get_clock()

    def destroy_publisher(self, publisher) -> bool:
        if isinstance(publisher, intra_process.IntraProcessPublisher):
            publisher.destroy()
            publisher = publisher.publisher
        return super().destroy_publisher(publisher)

    def destroy_subscription(self, subscription) -> bool:
        manager = intra_process.manager_for(self.context)
        if manager is not None:
            manager.remove_subscription(subscription)
        return super().destroy_subscription(subscription)


def declare_params(
    node: Node,
    default_files: Iterable[str],
    validate: Callable[[dict], object],
    extra_defaults: dict | None = None,
) -> dict:
    """Declare every default parameter on ``node``, read back the effective values, validate.

    ``validate(params)`` is the core ``from_params`` (or a function calling it); its
    :class:`ConfigError` propagates so the node refuses to start with a clear reason. Later
    ``ros2 param set`` calls are refused: these parameters are read once at start.
    """
    defaults = load_params(default_files, node_name=node.get_name())
    defaults.update(extra_defaults or {})
    for name, value in defaults.items():
        if node.has_parameter(name):
            continue
        descriptor = ParameterDescriptor(dynamic_typing=True, read_only=False)
        node.declare_parameter(name, value, descriptor)
    params = {name: node.get_parameter(name).value for name in defaults}
    check_overrides(node)
    validate(params)

    def refuse_live_change(changes) -> SetParametersResult:
        for change in changes:
            if change.name in RUNTIME_PARAMETERS:
                continue
            return SetParametersResult(
                successful=False,
                reason=f"parameter '{change.name}' is read at start only; restart the node",
            )
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(refuse_live_change)
    return params


def check_overrides(node: Node) -> None:
    """Refuse (:class:`ConfigError`) a parameter this process was given that no node declares
    (call it once the node has declared its parameters).

    rclpy hands a node every override of its command line (``--params-file``, ``-p``) and
    ignores those it does not declare. The parameter files are checked by
    :func:`~smc_stewart.core.parameter_check.check_param_files` (file, line, nearest key);
    what is left of the node's overrides came from ``-p``. A key another node of the graph
    declares is not refused: a ``/**`` section and ``-p`` reach every node of the process.
    """
    from smc_stewart.core.parameter_check import (
        check_param_files,
        check_parameter_names,
        params_files_in_ros_args,
    )

    check_param_files(params_files_in_ros_args(ros_argv()))
    declared = set(node.get_parameters_by_prefix(''))
    # rclpy keeps the node's overrides only in this attribute (no public accessor).
    overrides = getattr(node, '_parameter_overrides', {})
    unknown = check_parameter_names(
        [name for name in overrides if name not in declared], '--ros-args -p'
    )
    if unknown:
        raise ConfigError('; '.join(str(u) for u in unknown))


def poll_sim_clock(node: Node) -> Callable[[], None]:
    """Stop ``/clock`` from waking a node that reads the simulated time only now and then.

    Under ``use_sim_time`` rclpy's time source subscribes every node to ``/clock``, which in
    lockstep is a message (and a wake-up) per tick. For a node that does not subscribe to
    ``/clock`` itself, every ``/clock`` subscription is the time source's: they are polled
    (``tick_executor.set_polled``), and the returned function, called before the node reads
    its clock, takes what arrived, so the clock is then as new as it would have been.
    """
    from smc_stewart.nodes.tick_executor import set_polled, take_pending

    clock_subs = [sub for sub in node.subscriptions if sub.topic_name == CLOCK]
    for sub in clock_subs:
        set_polled(sub)

    def refresh() -> None:
        for sub in clock_subs:
            take_pending(sub)

    return refresh


EXECUTOR_ENV = 'SMC_STEWART_EXECUTOR'
EXECUTORS = ('tick', 'single_threaded', 'events')


def make_executor(**tick_options):
    """The executor of every node process: :class:`TickExecutor` (with ``tick_options``)
    unless the environment says ``SMC_STEWART_EXECUTOR=single_threaded`` (rclpy's own) or
    ``events`` (rclpy's experimental ``EventsExecutor``, spun from the main thread), for
    comparison. With rclpy 7.1.6 the graph does not run on ``events`` (docs/realtime.md): it
    is there to re-test a later rclpy. Intra-process delivery needs the TickExecutor."""
    choice = os.environ.get(EXECUTOR_ENV, 'tick') or 'tick'
    if choice not in EXECUTORS:
        raise ConfigError(f'{EXECUTOR_ENV}={choice!r}: expected one of {EXECUTORS}')
    if choice == 'single_threaded':
        return SingleThreadedExecutor()
    if choice == 'events':
        from rclpy.experimental import EventsExecutor

        return EventsExecutor()
    from smc_stewart.nodes.tick_executor import TickExecutor

    return TickExecutor(**tick_options)


_SIGINT_SEEN = threading.Event()
# Longest wait for the middleware's teardown once a node process stops (bounded_teardown).
TEARDOWN_TIMEOUT_S = 3.0  # within the launchers' 5 s between SIGINT and SIGTERM


def _stop_requested(signum, frame) -> None:
    """Python's part of a SIGINT: note it (rclpy's handler shuts the context down)."""
    _SIGINT_SEEN.set()


def stop_signals_shut_down_only() -> None:
    """Make SIGINT end a node process the way SIGTERM does: by the context's shutdown only.

    ``rclpy.init`` installs rclpy's handler, which shuts the context down from rclpy's own
    thread (the spin then ends) and chains to Python's handler. Python's default SIGINT
    handler raises KeyboardInterrupt wherever the main thread next checks for signals,
    which may already be the shutdown path (the bridge's safe hold, destroying the nodes):
    the process could then die there with exit code -2, its cleanup cut short (the likely
    cause of one such exit in CI under load), and a second Ctrl-C did that every time.
    Called before ``rclpy.init``, so that rclpy chains to this handler; main thread only
    (``signal`` requires it).
    """
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, _stop_requested)


@contextlib.contextmanager
def bounded_teardown(timeout_s: float = TEARDOWN_TIMEOUT_S):
    """Let the middleware's teardown (destroying nodes, shutting rclpy down) take at most
    ``timeout_s``; past that, print every thread's stack to stderr and exit with code 1.

    Fast DDS 2.14 (this rmw) can deadlock destroying a participant while remote endpoints
    of the same graph vanish (seen here when a whole graph stops at once: the main thread
    spun forever in ``DomainParticipant::set_listener`` under ``rmw_destroy_node``, holding
    the GIL, while two of its threads waited on each other's mutexes). Such a process
    ignored every signal but SIGKILL, and one whose launcher was killed first was left
    running at 76 % of a core. Everything that matters (the bridge's safe hold, the
    recorder's bag) is done before this; faulthandler's watchdog is a C thread, so it fires
    even while the main thread holds the GIL.
    """
    faulthandler.dump_traceback_later(timeout_s, exit=True)
    try:
        yield
    finally:
        faulthandler.cancel_dump_traceback_later()


_ROS_ARGV: list[str] = []  # the command line rclpy was initialised with (init_ros)


def ros_argv() -> list[str]:
    """The command line this process initialised rclpy with (:func:`init_ros`), else its own."""
    return _ROS_ARGV or list(sys.argv)


def init_ros(args: Sequence[str]) -> bool:
    """``rclpy.init(args)`` with :func:`stop_signals_shut_down_only` first; False (and the
    context shut down again) if a Ctrl-C came during the init, before rclpy's handler."""
    _ROS_ARGV[:] = list(args)
    stop_signals_shut_down_only()
    rclpy.init(args=list(args))
    if _SIGINT_SEEN.is_set():
        rclpy.try_shutdown()
        return False
    return True


class RunState:
    """What a node's fault handler may set for :func:`run_nodes`: the process's exit code."""

    def __init__(self) -> None:
        self.exit_code = 0


def run_nodes(
    factories: Sequence[Callable[[], Node]],
    argv: Sequence[str] | None = None,
    on_shutdown: Callable[[list[Node]], None] | None = None,
    *,
    intra_process_delivery: bool = False,
    on_node_fault: Callable[[list[Node], Node, str, RunState], None] | None = None,
    on_ready: Callable[[list[Node]], None] | None = None,
    realtime_priority: int | None = None,
) -> int:
    """The ros2/demos main() shape for one or several nodes on one executor.

    Ctrl-C (SIGINT) and SIGTERM both end the spin, the same way (see
    :func:`stop_signals_shut_down_only`); ``on_shutdown`` runs before the nodes are destroyed
    (the bridge uses it to put the drives in a safe hold first) and no further signal can
    cut it short. A :class:`ConfigError` at start is printed as one line and gives exit
    code 2.

    ``intra_process_delivery``: the nodes hand messages to each other directly
    (:mod:`smc_stewart.nodes.intra_process`; the caller has set the participant profile
    before this). ``on_node_fault(nodes, node, reason, state)``: a callback of ``node``
    raised; the executor has stopped that node, the handler decides for the rest (and may
    set ``state.exit_code``). Without it, an exception ends the process.

    Before the loop runs, the objects built at start-up are moved out of the garbage
    collector's reach (:func:`prepare_loop`), then, if the first node runs in real time
    (``use_sim_time`` false), the executor's thread gets the real-time settings of
    :func:`realtime_scheduling` at ``realtime_priority`` (None: the environment's
    :func:`realtime_priority_from_env`), and ``on_ready(nodes)`` is called.
    """
    if not init_ros(sys.argv if argv is None else argv):  # argv[0] is the program
        return 0
    nodes: list[Node] = []
    executor = None
    state = RunState()
    code = 0
    context = rclpy.get_default_context()
    try:
        if intra_process_delivery:
            intra_process.install(context)
        options = {}
        if on_node_fault is not None:
            options = {
                'isolate_faults': True,
                'on_node_fault': lambda node, reason: on_node_fault(nodes, node, reason, state),
            }
        executor = make_executor(**options)
        for factory in factories:
            node = factory()
            nodes.append(node)
            executor.add_node(node)
        prepare_loop()
        if nodes and not nodes[0].get_parameter('use_sim_time').value:
            priority = (
                realtime_priority_from_env() if realtime_priority is None else realtime_priority
            )
            nodes[0].get_logger().info(f'executor: {realtime_scheduling(priority)}')
        if on_ready is not None:
            on_ready(nodes)
        executor.spin()
    except ExternalShutdownException:  # Ctrl-C / SIGTERM during the spin
        pass
    except ConfigError as exc:  # first: a refused start (e.g. a drive that does not answer)
        print(f'error: {exc}', file=sys.stderr)  # may also be a RuntimeError
        code = 2
    except RuntimeError:
        if rclpy.ok():
            raise
        # SIGTERM shut the context down while a callback was publishing (RCLError): a stop.
    finally:
        if on_shutdown is not None:
            on_shutdown(nodes)
        with bounded_teardown():
            for node in nodes:
                if executor is not None:
                    executor.remove_node(node)
                node.destroy_node()
            if executor is not None:
                executor.shutdown()
            rclpy.try_shutdown()
            intra_process.uninstall(context)
    return code or state.exit_code


PR_SET_TIMERSLACK = 29  # prctl(2) option: this thread's timer slack (ns)
# SCHED_FIFO priority of a graph process's executor in real time (0: normal scheduling),
# unless the environment says SMC_STEWART_REALTIME_PRIORITY=N (0..99).
REALTIME_PRIORITY_ENV = 'SMC_STEWART_REALTIME_PRIORITY'
DEFAULT_REALTIME_PRIORITY = 50


def realtime_priority_from_env() -> int:
    """The SCHED_FIFO priority for real time: ``$SMC_STEWART_REALTIME_PRIORITY`` (0..99; an
    empty value means 0) or :data:`DEFAULT_REALTIME_PRIORITY`."""
    text = os.environ.get(REALTIME_PRIORITY_ENV)
    if text is None:
        return DEFAULT_REALTIME_PRIORITY
    try:
        priority = int(text or 0)
    except ValueError:
        raise ConfigError(
            f'${REALTIME_PRIORITY_ENV} = {text!r}: must be an integer 0..99'
        ) from None
    if not 0 <= priority <= 99:
        raise ConfigError(f'${REALTIME_PRIORITY_ENV} = {text!r}: must be 0..99')
    return priority


def realtime_scheduling(priority: int) -> str:
    """Real-time settings of this process: timer slack 1 ns for the calling thread (the
    executor's; the kernel's default 50 us lets a timer wake that much late) and, if
    ``priority`` > 0, ``SCHED_FIFO`` at that priority (as ros2_control's node does; needs
    root or CAP_SYS_NICE; the kernel's real-time throttling still leaves 5 % of each second
    to the rest) for every thread of the process: the middleware's receive threads are the
    ones that wake the executor when a message comes, so they must not wait behind other
    processes' work either. Threads created afterwards inherit it. A sentence saying what
    took effect (and why not, if the priority was refused), for the log.
    """
    import ctypes

    done = []
    if sys.platform.startswith('linux'):
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.prctl(PR_SET_TIMERSLACK, 1, 0, 0, 0) == 0:
            done.append('timer slack 1 ns')
    if priority > 0:
        param = os.sched_param(priority)
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, param)
        except (PermissionError, OSError, AttributeError) as exc:
            done.append(f'SCHED_FIFO priority {priority} refused ({exc}): normal scheduling')
        else:
            threads = 1 + sum(_set_fifo(int(tid), param) for tid in _other_threads())
            done.append(f'SCHED_FIFO priority {priority} ({threads} threads)')
    return ', '.join(done) or 'no real-time settings available on this system'


def _other_threads() -> list[str]:
    try:
        tids = os.listdir('/proc/self/task')
    except OSError:
        return []
    return [tid for tid in tids if int(tid) != threading.get_native_id()]


def _set_fifo(tid: int, param) -> bool:
    try:
        os.sched_setscheduler(tid, os.SCHED_FIFO, param)
    except OSError:  # the thread ended meanwhile
        return False
    return True


def prepare_loop() -> None:
    """Start-up is over: the kernels ready, and what start-up built frozen out of the garbage
    collector's generations.

    A full collection walks every tracked object: after the imports (rclpy, numpy, scipy,
    numba, python-control) that is a few hundred thousand, tens of milliseconds at a time,
    which at 1 kHz is tens of missed periods. ``gc.freeze()`` moves everything alive now to a
    permanent generation that collections skip; the loop itself allocates little that
    lives, so the young generations stay small and cheap (see docs/realtime.md).
    """
    import gc

    from smc_stewart.core import compiled

    compiled.warm_up(only_loaded=True)  # the kernels in use, compiled before the loop runs
    gc.collect()
    gc.freeze()


def parse_node_args(
    prog: str, description: str, argv: Sequence[str] | None, add_arguments=None
) -> list[str]:
    """Handle ``--help`` (and any app options) of a ROS executable; return rclpy's argv.

    ``argv`` excludes the program name (None: ``sys.argv[1:]``). ``add_arguments(parser)``
    may add options; the parsed namespace is then returned as the second item.
    """
    import argparse

    from smc_stewart.cli import split_ros_args

    argv = list(sys.argv[1:] if argv is None else argv)
    app, _ros = split_ros_args(argv)
    parser = argparse.ArgumentParser(prog=prog, description=description)
    if add_arguments is not None:
        add_arguments(parser)
    namespace = parser.parse_args(app)
    full = [prog, *argv]
    return (full, namespace) if add_arguments is not None else full
