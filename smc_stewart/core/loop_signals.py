"""Sampled signals every limb loop keeps: the commands in flight and backward-difference rates.

Commands reach the plant ``control.transport_delay_samples`` (``d``) ticks after they are
computed and then act over one period, so the input that acted over ``[k-1, k]`` is the one
issued at ``k - 1 - d`` (:class:`CommandDelay`); the observers are fed that input. Rates of
measured signals are backward differences (2.16) (:class:`BackwardDifference`).
"""

from __future__ import annotations

import numpy as np

__all__ = ['BackwardDifference', 'CommandDelay']


class CommandDelay:
    """The last ``d + 1`` commands of ``n`` channels issued to a plant with ``d`` ticks of delay.

    Parameters
    ----------
    delay : int
        ``d``, ticks from issue to the start of the period the command acts over.
    n : int
    initial : float or ndarray (n,)
        The command acting before the first one issued (output units).
    """

    def __init__(self, delay: int, n: int, initial: np.ndarray | float = 0.0):
        self.delay = delay
        self.n = n
        self.reset(initial)

    def reset(self, initial: np.ndarray | float) -> None:
        """Forget the commands issued; ``initial`` acts until the first one arrives."""
        start = np.broadcast_to(np.asarray(initial, dtype=float), (self.n,))
        # newest first: [issued k-1, issued k-2, ..., issued k-1-delay]
        self._buf = [start.copy() for _ in range(self.delay + 1)]

    def push(self, command: np.ndarray) -> None:
        """Issue this tick's command (kept by reference)."""
        self._buf.insert(0, command)
        self._buf.pop()

    def applied_last(self) -> np.ndarray:
        """The command that acted over the last period, shape (n,)."""
        return self._buf[-1]

    def in_flight(self) -> list[np.ndarray]:
        """Commands issued but still to act, oldest first (``d`` of them)."""
        return self._buf[-2::-1]


class BackwardDifference:
    """Rate of a sampled signal of ``n`` channels, ``(y(k) - y(k-1)) / T_s`` (2.16) (unit/s).

    Zero on the first sample after :meth:`reset`.
    """

    def __init__(self, period_s: float, n: int):
        self.n = n
        self._period_0d = np.array(period_s)  # faster with (n,) arrays than a Python float
        self.reset()

    def reset(self) -> None:
        """Forget the previous sample."""
        self._prev: np.ndarray | None = None

    def __call__(self, sample: np.ndarray) -> np.ndarray:
        """Take ``y(k)`` (kept by reference) and return its rate, shape (n,)."""
        prev, self._prev = self._prev, sample
        return np.zeros(self.n) if prev is None else (sample - prev) / self._period_0d
