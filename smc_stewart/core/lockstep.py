"""When the next lockstep tick may come: the bridge's wait for the limbs' commands.

In lockstep (``use_sim_time``) the bridge owns ``/clock``, and tick k+1 comes only once
every limb answered the sample of tick k, so a run is the same whatever the machine's load
(ARCHITECTURE.md section 2). The wall-clock bounds of that wait are kept here
(:class:`LockstepGate`); the ``bridge`` node asks on every command and on a steady-clock poll:

- Start-up: the first tick waits until the controller of every limb is there (the node
  says which are: their command publisher matched), for at most
  ``lockstep.startup_timeout_s``; the clock then starts without the ones still missing,
  named. Separate processes take seconds to start, and a tick nobody could answer yet would
  only be advanced past.
- Every tick: a limb that has not answered within ``lockstep.timeout_s`` is *silent*: the
  tick comes without it, and later ticks do not wait for it until it sends a command again.
  A dead controller thus costs one timeout, not one per tick: its command ages by one
  period per tick and the watchdog holds every limb ``watchdog.stale_limit_periods`` ticks
  later, about one timeout after it went silent (the hold names it). A tick with no limb to
  wait for (every one silent) is due at once; the node's poll then paces the ticks.

While every limb answers in time nothing here acts: the ticks follow the commands alone,
as deterministic as before. Times are seconds of a monotonic clock (``time.monotonic()``).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from smc_stewart.core.params import require_float

__all__ = ['LockstepGate', 'StartCheck', 'TickTimeout']

STARTUP_SETTLE_S = 0.05  # seconds every controller is there before the first tick (below)
TIMEOUT_REPORT_EVERY = 100  # a limb timed out before is reported again every this many timeouts


@dataclass(frozen=True)
class StartCheck:
    """The start-up wait at one poll: may the first tick come, and what to say (``''``:
    nothing). ``info`` is the one line when the wait begins and the one when it ends with
    every controller there; ``warning`` the one when it ends without some (``missing``)."""

    due: bool
    missing: tuple[int, ...]
    info: str = ''
    warning: str = ''


@dataclass(frozen=True)
class TickTimeout:
    """A tick that comes without waiting any longer: the limbs that just became silent (1-based;
    empty when no limb was left to wait for) and the warning to log (``''``: none)."""

    silent: tuple[int, ...]
    warning: str = ''


class LockstepGate:
    """The lockstep wait of the module docstring, for ``n_limbs`` limbs (numbered from 1).

    Parameters
    ----------
    n_limbs : int
        Number of limbs (6).
    timeout_s : float
        Longest wait for a limb's command at a tick (``lockstep.timeout_s``) [s].
    startup_timeout_s : float
        Longest wait for every limb's controller before the first tick
        (``lockstep.startup_timeout_s``) [s].
    settle_s : float
        The first tick comes once every controller has been there this long [s]: a
        controller's command publisher is seen first, its subscriptions (the sample it
        answers, the reference it waits for) a moment later.
    """

    IDLE, STARTING, TICKING = 'idle', 'starting', 'ticking'

    def __init__(
        self,
        n_limbs: int,
        timeout_s: float,
        startup_timeout_s: float,
        settle_s: float = STARTUP_SETTLE_S,
    ) -> None:
        if timeout_s <= 0 or startup_timeout_s < 0 or settle_s < 0:
            raise ValueError(
                f'timeout_s = {timeout_s!r} must be > 0, startup_timeout_s = '
                f'{startup_timeout_s!r} and settle_s = {settle_s!r} >= 0'
            )
        self.n_limbs = n_limbs
        self.timeout_s = timeout_s
        self.startup_timeout_s = startup_timeout_s
        self.settle_s = settle_s
        self.phase = self.IDLE
        self.silent: set[int] = set()  # limbs not waited for until they send again
        self.timeouts = 0  # ticks that came after the full wait
        self._since = 0.0  # when the current wait began (start-up or tick)
        self._all_there_since: float | None = None
        self._said_waiting = False
        self._reported: set[int] = set()  # limbs named in a timeout warning so far

    @classmethod
    def from_params(cls, params: dict, n_limbs: int) -> LockstepGate:
        """From ``lockstep.timeout_s`` and ``lockstep.startup_timeout_s`` (config/bridge.yaml)."""
        return cls(
            n_limbs,
            require_float(params, 'lockstep.timeout_s', min_value=0.001),
            require_float(params, 'lockstep.startup_timeout_s', min_value=0.0),
        )

    # ---- start-up ------------------------------------------------------------------------

    @property
    def starting(self) -> bool:
        """The clock was asked to start and waits for the controllers."""
        return self.phase == self.STARTING

    def request_start(self, now_s: float) -> None:
        """Start the clock as soon as every controller is there (autostart, /bridge/start)."""
        if self.phase == self.IDLE:
            self.phase = self.STARTING
            self._since = now_s
            self._all_there_since = None

    def check_start(self, now_s: float, present: Sequence[bool]) -> StartCheck:
        """At ``now_s``, with ``present[i]`` true if limb i+1's controller is there: may the
        first tick come? Once it may, the gate is ticking (the node then advances)."""
        if self.phase != self.STARTING:
            return StartCheck(self.phase == self.TICKING, ())
        missing = tuple(i + 1 for i, there in enumerate(present) if not there)
        waited = now_s - self._since
        if not missing:
            if self._all_there_since is None:
                self._all_there_since = now_s
            if now_s - self._all_there_since >= self.settle_s:
                self.phase = self.TICKING
                info = (
                    f'every limb controller is there after {waited:.1f} s: lockstep clock started'
                    if self._said_waiting
                    else ''
                )
                return StartCheck(True, (), info=info)
            return StartCheck(False, ())
        self._all_there_since = None
        if waited >= self.startup_timeout_s:
            self.phase = self.TICKING
            self.silent.update(missing)  # nothing to wait for at the first tick either
            return StartCheck(
                True,
                missing,
                warning=(
                    f'no controller for limb(s) {list(missing)} after '
                    f'{self.startup_timeout_s:g} s: lockstep clock started without them '
                    '(no motion until every limb has sent a command)'
                ),
            )
        info = ''
        if not self._said_waiting:
            self._said_waiting = True
            info = (
                f'waiting for limb controllers {list(missing)} before starting the lockstep '
                f'clock (at most {self.startup_timeout_s:g} s)'
            )
        return StartCheck(False, missing, info=info)

    # ---- every tick ----------------------------------------------------------------------

    def tick_started(self, now_s: float) -> None:
        """A tick's sample went out at ``now_s``: the wait for its answers begins."""
        self.phase = self.TICKING
        self._since = now_s

    def answered(self, limb: int) -> None:
        """Limb ``limb`` (1-based) sent a command (accepted, whatever sample it answers): it
        is waited for again."""
        if self.silent:
            self.silent.discard(limb)

    def complete(self, missing: Iterable[int]) -> bool:
        """Every limb waited for has answered this tick (``missing``: the 1-based limbs that
        have not, silent or not)."""
        return all(limb in self.silent for limb in missing)

    def overdue(self, now_s: float, tick: int, missing: Sequence[int]) -> TickTimeout | None:
        """At ``now_s``, with ``missing`` (1-based) not having answered ``tick``: None to wait
        on, else the tick comes now (the limbs that time out become silent)."""
        waiting_for = [limb for limb in missing if limb not in self.silent]
        if not waiting_for:
            return TickTimeout(())  # nobody left to wait for
        if now_s - self._since < self.timeout_s:
            return None
        self.timeouts += 1
        self.silent.update(waiting_for)
        new = [limb for limb in waiting_for if limb not in self._reported]
        self._reported.update(waiting_for)
        warning = ''
        if new or self.timeouts % TIMEOUT_REPORT_EVERY == 0:
            warning = (
                f'lockstep tick {tick}: no command from limb(s) {waiting_for} within '
                f'{self.timeout_s:g} s; advancing without them, and not waiting for them '
                'again until they send'
            )
        return TickTimeout(tuple(waiting_for), warning)
