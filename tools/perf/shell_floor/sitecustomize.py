"""The Python shells' floor: the graph's nodes with their core computation replaced by its
first result (measurement tool, not part of the package).

Imported by the interpreter at start-up when this directory is on ``PYTHONPATH``; does
nothing unless ``SMC_SHELL_FLOOR=1``. Then in every process of the graph:

- the simulated limbs (``SimBackend.advance`` / ``read``: plant, sensors) stand still and
  return their first measurement;
- the bridge's forward kinematics (``PoseTracker.update``, measured and true pose) returns
  its first solution;
- the trajectory's planner (``MotionPlanner.step``: profile, inverse kinematics, the
  reachability verdict) returns its first reference;
- each limb controller's law returns its first command and ``reset`` does nothing.

Everything else runs as it is: the executor, the subscriptions and publications over DDS,
the CDR decode and encode, the bridge's command checks, watchdog and lockstep, the
controllers' hold detection, the recorder. So ``smc-stewart bench rate`` and ``demo`` run
under it measure what the rclpy shells cost with a free core (a compiled core's lower
bound), to compare with the same runs on the real core and with the C probes'
(``tools/perf/bench_rate_c_probes.py``). Tracking figures under it mean nothing.
Run by ``tools/perf/bench_shell_floor.py``.
"""

import os

if os.environ.get('SMC_SHELL_FLOOR') == '1':

    def _install() -> None:
        import functools

        from smc_stewart.core import kinematics, motion_planner
        from smc_stewart.hardware import sim
        from smc_stewart.nodes import limb_controller

        def first_result(fn):
            """``fn`` computed once per instance (or once, for a plain function)."""
            attr = f'_shell_floor_{fn.__name__}'

            @functools.wraps(fn)
            def method(self, *args, **kwargs):
                if not hasattr(self, attr):
                    setattr(self, attr, fn(self, *args, **kwargs))
                return getattr(self, attr)

            return method

        sim.SimBackend.advance = lambda self: None
        sim.SimBackend.read = first_result(sim.SimBackend.read)
        sim.SimBackend.true_tip_position_m = first_result(sim.SimBackend.true_tip_position_m)

        update = kinematics.PoseTracker.update
        solved = {}  # by the lengths (the measured and the true pose's stand still)

        def pose_update(self, lengths_m):
            key = (id(self), lengths_m.tobytes())
            if key not in solved:
                solved[key] = update(self, lengths_m)
            self.pose = solved[key]
            return self.pose

        kinematics.PoseTracker.update = pose_update

        planner_step = motion_planner.MotionPlanner.step

        def step(self, t_s):
            if not hasattr(self, '_shell_floor_step'):
                reference, verdicts = planner_step(self, t_s)
                self._shell_floor_step = reference
                return reference, verdicts
            return self._shell_floor_step, []

        motion_planner.MotionPlanner.step = step

        make = limb_controller.make_limb_controller

        class FirstCommandLaw:
            """The law's first command, every sample; its diagnostics as they were then."""

            def __init__(self, law):
                self._law = law
                self._first = None

            def reset(self, **_kwargs):
                pass

            def step(self, *args):
                if self._first is None:
                    self._first = self._law.step(*args)
                return self._first

            def diagnostics(self):
                return self._law.diagnostics()

        limb_controller.make_limb_controller = lambda *a, **k: FirstCommandLaw(make(*a, **k))

    _install()
