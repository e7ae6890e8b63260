"""The interface every bridge back-end meets (simulated plants, CANopen drives).

The bridge calls, once per loop period and in this order: :meth:`Backend.advance` (the
outputs applied at the previous tick act for one period: a simulator integrates, hardware
lets time pass), :meth:`Backend.read` (sample the sensors), then :meth:`Backend.apply` or
:meth:`Backend.hold` (the outputs for the coming period). So a command computed from the
sample of tick k is applied from tick k+1: one period of transport delay, as on a real rig.
"""

from __future__ import annotations

import abc

import numpy as np

__all__ = ['Backend', 'BackendFault']


class BackendFault(RuntimeError):  # noqa: N818 (a fault, named as drives name it)
    """A back-end condition that requires the safe hold (drive fault, bus error, ...)."""


class Backend(abc.ABC):
    """Six dual-stage limbs behind one interface. Arrays are shape (6,), SI units."""

    n_limbs: int = 6

    @abc.abstractmethod
    def advance(self) -> None:
        """Let one loop period pass with the outputs last applied."""

    @abc.abstractmethod
    def read(self) -> tuple[np.ndarray, np.ndarray]:
        """Measured ``(macro_position_m, tip_position_m)``, elongations from home."""

    @abc.abstractmethod
    def apply(self, current_a: np.ndarray, voltage_v: np.ndarray) -> None:
        """Outputs for the coming period: motor currents (A) and piezo voltages (V)."""

    def hold(self) -> None:
        """Safe hold: motor current 0, every piezo at its last voltage."""
        self.apply(np.zeros(self.n_limbs), self.applied_voltage_v.copy())

    @property
    @abc.abstractmethod
    def applied_current_a(self) -> np.ndarray:
        """Motor currents in force now (A), after any clipping by the drive."""

    @property
    @abc.abstractmethod
    def applied_voltage_v(self) -> np.ndarray:
        """Piezo voltages in force now (V), after any clipping by the amplifier."""

    def true_tip_position_m(self) -> np.ndarray | None:
        """Noise-free tip elongations where known (simulation), else None."""
        return None

    def diagnostics(self) -> dict:
        """Back-end figures for /diagnostics (plain floats, lists or strings)."""
        return {}

    def check_faults(self) -> str:
        """'' when healthy, else the reason the limbs must hold (names drive and cause)."""
        return ''

    def close(self) -> None:  # noqa: B027 (optional hook: the simulator has nothing to release)
        """Release the hardware (after a hold)."""
