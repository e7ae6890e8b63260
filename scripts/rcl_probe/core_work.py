"""The real core's per-tick computation for the composed C probe (``probe composed-core``).

Called by ``probe.c`` (embedded Python) in the places the graph's nodes compute: the bridge
(the six simulated limbs' step, their read-out and the forward kinematics of the measured
pose, smc_stewart.nodes.bridge), the trajectory (the planner's tick with its inverse
kinematics, smc_stewart.nodes.trajectory) and each limb controller (one step of its
dual-stage law, smc_stewart.nodes.limb_controller), with the nodes' default parameters and
core objects. The data passes between them here, in Python, while the probes' DDS messages
carry templates: the costs and where they fall in the tick are the graph's, the message
encoding and decoding are left to the (compiled) shell. Measurement only.

``SMC_PROBE_PARAMS``: parameter files on top of the nodes' defaults (``os.pathsep``-separated;
e.g. ``config/presets/rate_2000hz.yaml``, whose gains the 2 kHz loop needs).
``SMC_PROBE_VECTORISED=1``: the first controller of a tick steps all six limbs' laws as one
vectorised controller (n = 6) and the other five only publish: the laws as one process
would run them.
"""

from __future__ import annotations

import os

import numpy as np

from smc_stewart.core.dual_stage import make_limb_controller
from smc_stewart.core.geometry import PlatformGeometry
from smc_stewart.core.kinematics import forward_kinematics
from smc_stewart.core.motion_planner import MotionPlanner
from smc_stewart.core.params import load_params
from smc_stewart.hardware.sim import SimBackend
from smc_stewart.nodes import bridge as bridge_node
from smc_stewart.nodes import limb_controller as controller_node
from smc_stewart.nodes import trajectory as trajectory_node

N_LIMBS = 6


class _Graph:
    def __init__(self, rate_hz: float) -> None:
        files = [f for f in os.environ.get('SMC_PROBE_PARAMS', '').split(os.pathsep) if f]

        def params(defaults, node_name):
            return {**load_params(defaults, files, node_name), 'rate_hz': float(rate_hz)}

        bridge = params(bridge_node.DEFAULT_FILES, 'bridge')
        self.geometry = PlatformGeometry.from_params(bridge)
        self.backend = SimBackend(bridge, self.geometry)
        self.pose = None
        self.macro, self.tip = self.backend.read()
        self.current_a = np.array(self.backend.applied_current_a, dtype=float)
        self.voltage_v = np.array(self.backend.applied_voltage_v, dtype=float)
        trajectory = params(trajectory_node.DEFAULT_FILES, 'trajectory')
        self.planner = MotionPlanner.from_params(trajectory)
        self.period_s = 1.0 / rate_hz
        self.t_s = 0.0
        self.reference = self.planner.step(0.0)[0]
        controller = params(controller_node.DEFAULT_FILES, 'limb_controller_1')
        self.vectorised = os.environ.get('SMC_PROBE_VECTORISED') == '1'
        # One law for the six limbs, or one per limb (as the controller nodes); each starts as
        # a controller node does at its first sample, from what acts and what is measured.
        per_limb = [slice(i, i + 1) for i in range(N_LIMBS)]
        groups = [slice(0, N_LIMBS)] if self.vectorised else per_limb
        self.laws = []
        for limbs in groups:
            law = make_limb_controller(
                controller, n_limbs=limbs.stop - limbs.start, period_s=self.period_s
            )
            law.reset(
                current_a=self.current_a[limbs],
                voltage_v=self.voltage_v[limbs],
                macro_position_m=self.macro[limbs],
                tip_position_m=self.tip[limbs],
            )
            self.laws.append((limbs, law))

    def bridge(self) -> None:
        # As BridgeNode._advance_tick: the period ends under the outputs applied at the last
        # tick, then the commands computed since (from the last state) are applied: one
        # period of transport delay, as the laws assume.
        self.backend.advance()
        self.macro, self.tip = self.backend.read()
        self.backend.apply(self.current_a, self.voltage_v)
        g = self.geometry
        self.pose = forward_kinematics(g, g.home_lengths_m + self.tip, seed=self.pose).pose

    def trajectory(self) -> None:
        self.t_s += self.period_s
        self.reference = self.planner.step(self.t_s)[0]

    def controller(self, index: int) -> None:
        """Controller ``index``'s step: its limb's law, or (vectorised) all six at the first."""
        if self.vectorised and index:
            return
        limbs, law = self.laws[index]
        ref = self.reference
        current, voltage = law.step(
            ref.elongations_m[limbs],
            ref.elongation_rates_m_s[limbs],
            self.macro[limbs],
            self.tip[limbs],
        )
        self.current_a[limbs], self.voltage_v[limbs] = current, voltage


_graph: _Graph | None = None


def setup(rate_hz: float) -> None:
    global _graph
    _graph = _Graph(rate_hz)


def bridge_tick() -> None:
    _graph.bridge()


def trajectory_tick() -> None:
    _graph.trajectory()


def controller_tick(index: int) -> None:
    _graph.controller(index)
