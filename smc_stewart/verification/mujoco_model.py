"""A MuJoCo model of the 6-SPS Stewart platform, generated from our geometry.

The thesis checked its inverse kinematics (6.33) with an MSC.ADAMS model of the platform
(section 6.5.1, Figures 6.3-6.11). This module builds the same check on an independent
physics engine: :func:`build_mjcf` writes the MJCF text of the mechanism from a
:class:`~smc_stewart.core.geometry.PlatformGeometry` and :class:`MujocoModelOptions`, and
:class:`MujocoPlatform` compiles it, drives the limbs and reads the plate pose, the
constraint residual and the limb forces back from MuJoCo's own state.

The mechanism (all names are ``limb<i>_*`` with ``i`` = 1..6):

- ``world``: the base, fixed; the base joint centres ``a_i`` are the origins of the limbs.
- ``limb<i>_lower`` (cylinder) hangs from the world at ``a_i`` by a **ball** joint
  ``limb<i>_base``; its z axis points along the limb's home direction.
- ``limb<i>_upper`` (rod) slides in it along that axis: **slide** joint ``limb<i>_slide``,
  zero at the home length. Its tip carries the site ``limb<i>_tip``.
- ``platform`` is a **free** body (the plate, frame B, origin at P) with the sites
  ``platform_joint<i>`` at ``b_i``. Equality constraints ``connect`` tie each rod tip to its
  plate site: a second ball joint, which closes the six kinematic loops.
- A ``joint`` equality ``limb<i>_length`` fixes each slide to a commanded elongation
  (``eq_data[0]`` = the polynomial's constant term, changed at run time).

So each limb is spherical-prismatic-spherical, exactly the 6-SPS of chapter 6. Ball + ball
leaves each limb free to spin about its own axis: the idle degree of freedom every SPS limb
has. It moves no joint centre, so it cannot change the plate pose, and with the limb's
centre of mass on its axis and gravity compensated it carries no load; joint damping stops
it. A universal + ball pair would remove it but would add hinge axes the thesis never
specifies, so we keep the symmetric SPS.

Why this is independent of our kinematics: the model is given only the joint centres
``a_i``, ``b_i`` and the home height (inputs, as the ADAMS model was given Table 6.1); the
limb lengths at home are measured in the model itself (:attr:`MujocoPlatform.
model_home_lengths_m`, from the compiled site positions); the plate pose then follows from
MuJoCo's constraint solver enforcing ``|tip_i - B_i| = 0``, never from eq. (6.33) or our
Newton-Raphson forward kinematics.

Constraints in MuJoCo are soft: a constraint of impedance ``d`` and time constant ``tc``
behaves like a spring whose static deflection under a load is about
``(1 - d) / d * a * (d tc)^2`` for the acceleration ``a`` the load would cause unconstrained.
The defaults (``tc`` = twice the time step, ``d`` = 0.9999, MuJoCo's maximum) make the sag
under a 2 kg payload about 1e-9 m at a 0.1 ms step; it shrinks with the square of the step.
The residual is reported, so the check says how rigid its reference was.

Limb masses are gravity compensated (``gravcomp = 1``), so in statics the limbs are
two-force members as the Jacobian statics ``F = J^-T w`` assume (see
:mod:`smc_stewart.core.platform_load`); they keep their inertia for the dynamics.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from smc_stewart.core.geometry import N_LIMBS, PlatformGeometry
from smc_stewart.core.params import ConfigError, require_array, require_float, require_int

__all__ = [
    'PLATFORM_BODY',
    'MujocoModelOptions',
    'build_mjcf',
    'MujocoPlatform',
    'limb_name',
]

# Name of the plate body (its frame is the platform frame B, origin at P).
PLATFORM_BODY = 'platform'
# MuJoCo's bounds on the constraint impedance d (mjMINIMP, mjMAXIMP in mjmodel.h).
_MIN_IMPEDANCE = 1e-4
_MAX_IMPEDANCE = 0.9999
# Visual sizes only (m): they carry no mass (every body has an explicit inertial).
_LIMB_RADIUS_M = 0.008
_PLATE_THICKNESS_M = 0.005
# Radius of gyration of each limb half about its own axis, as a fraction of the rod radius,
# and about a transverse axis, as a fraction of the half-length (a slender rod: 1/sqrt(12)).
_AXIAL_GYRATION = 0.7
_TRANSVERSE_GYRATION = 1.0 / math.sqrt(12.0)


def limb_name(i: int, part: str) -> str:
    """MJCF name of a limb element: ``limb<i+1>_<part>`` for 0-based limb index ``i``."""
    return f'limb{i + 1}_{part}'


def _num(x: float) -> str:
    """A float as MJCF text that parses back to the same double (17 significant digits)."""
    return format(float(x), '.17g')


def _vec(values) -> str:
    return ' '.join(_num(v) for v in np.ravel(values))


@dataclass(frozen=True)
class MujocoModelOptions:
    """Physics options of the generated model (``verification.model.*`` in verification.yaml).

    Attributes
    ----------
    timestep_s : float
        Integration step (s).
    gravity_m_s2 : float
        Gravitational acceleration along ``-z`` of frame ``base`` (m/s^2); 0 switches it off.
    payload_mass_kg : float
        Mass of the plate with its payload (kg), lumped in one rigid body.
    payload_com_m : ndarray (3,)
        Centre of mass of plate + payload in the platform frame, from P (m).
    limb_mass_kg : float
        Mass of each limb (kg), split equally between its two bodies; gravity compensated.
    joint_damping_n_m_s : float
        Viscous damping of every ball joint (N m s/rad) and every slide joint (N s/m): it
        makes the mechanism settle and vanishes at rest, so it never biases the statics.
    solref_timeconst_s, solref_dampratio : float
        MuJoCo ``solref`` of every equality constraint: time constant (s) and damping ratio.
        The time constant must be at least twice the step (MuJoCo's stability floor).
    solimp : ndarray (5,)
        MuJoCo ``solimp`` (dmin, dmax, width m, midpoint, power) of every equality.
    solver_tolerance : float
        Newton solver tolerance (MuJoCo ``tolerance``).
    solver_iterations : int
        Newton solver iteration cap.
    """

    timestep_s: float = 1e-4
    gravity_m_s2: float = 9.80665
    payload_mass_kg: float = 2.0
    payload_com_m: np.ndarray = (0.0, 0.0, 0.0)  # type: ignore[assignment]
    limb_mass_kg: float = 0.1
    joint_damping_n_m_s: float = 0.01
    solref_timeconst_s: float = 2e-4
    solref_dampratio: float = 1.0
    solimp: np.ndarray = (0.9999, 0.9999, 0.001, 0.5, 2.0)  # type: ignore[assignment]
    solver_tolerance: float = 1e-14
    solver_iterations: int = 100

    def __post_init__(self):
        put = object.__setattr__
        prefix = 'verification.model.'

        def positive(name, value, *, allow_zero=False):
            value = float(value)
            bad = not math.isfinite(value) or (value < 0 if allow_zero else value <= 0)
            if bad:
                rule = '>= 0' if allow_zero else '> 0'
                raise ConfigError(f"'{prefix}{name}' = {value!r}: must be finite and {rule}")
            put(self, name, value)

        positive('timestep_s', self.timestep_s)
        positive('gravity_m_s2', self.gravity_m_s2, allow_zero=True)
        positive('payload_mass_kg', self.payload_mass_kg)
        positive('limb_mass_kg', self.limb_mass_kg)
        positive('joint_damping_n_m_s', self.joint_damping_n_m_s, allow_zero=True)
        positive('solref_timeconst_s', self.solref_timeconst_s)
        positive('solref_dampratio', self.solref_dampratio)
        positive('solver_tolerance', self.solver_tolerance)
        if self.solref_timeconst_s < 2.0 * self.timestep_s:
            raise ConfigError(
                f"'{prefix}solref_timeconst_s' = {self.solref_timeconst_s!r}: must be >= 2 x "
                f"'{prefix}timestep_s' = {2.0 * self.timestep_s!r} (MuJoCo would silently "
                'soften it to that)'
            )
        com = np.asarray(self.payload_com_m, dtype=float)
        if com.shape != (3,) or not np.all(np.isfinite(com)):
            raise ConfigError(
                f"'{prefix}payload_com_m' = {np.asarray(self.payload_com_m).tolist()}: "
                'must be 3 finite numbers (m, platform frame)'
            )
        put(self, 'payload_com_m', com)
        imp = np.asarray(self.solimp, dtype=float)
        if imp.shape != (5,) or not np.all(np.isfinite(imp)):
            raise ConfigError(
                f"'{prefix}solimp' = {np.asarray(self.solimp).tolist()}: must be 5 finite "
                'numbers (dmin, dmax, width, midpoint, power)'
            )
        dmin, dmax, width, midpoint, power = imp
        if not (
            _MIN_IMPEDANCE <= dmin <= _MAX_IMPEDANCE
            and _MIN_IMPEDANCE <= dmax <= _MAX_IMPEDANCE
            and width > 0
            and 0 < midpoint < 1
            and power >= 1
        ):
            raise ConfigError(
                f"'{prefix}solimp' = {imp.tolist()}: need {_MIN_IMPEDANCE} <= dmin, dmax <= "
                f'{_MAX_IMPEDANCE}, width > 0, 0 < midpoint < 1, power >= 1'
            )
        put(self, 'solimp', imp)
        iterations = self.solver_iterations
        if isinstance(iterations, bool) or not isinstance(iterations, int) or iterations < 1:
            raise ConfigError(f"'{prefix}solver_iterations' = {iterations!r}: must be an int >= 1")

    @classmethod
    def from_params(cls, params: Mapping[str, Any]) -> MujocoModelOptions:
        """From flattened parameters ``verification.model.*`` (config/verification.yaml).

        Raises
        ------
        ConfigError
            Naming the key, the value and the rule.
        """
        key = 'verification.model.'
        return cls(
            timestep_s=require_float(params, key + 'timestep_s'),
            gravity_m_s2=require_float(params, key + 'gravity_m_s2'),
            payload_mass_kg=require_float(params, key + 'payload_mass_kg'),
            payload_com_m=require_array(params, key + 'payload_com_m', shape=(3,)),
            limb_mass_kg=require_float(params, key + 'limb_mass_kg'),
            joint_damping_n_m_s=require_float(params, key + 'joint_damping_n_m_s'),
            solref_timeconst_s=require_float(params, key + 'solref_timeconst_s'),
            solref_dampratio=require_float(params, key + 'solref_dampratio'),
            solimp=require_array(params, key + 'solimp', shape=(5,)),
            solver_tolerance=require_float(params, key + 'solver_tolerance'),
            solver_iterations=require_int(params, key + 'solver_iterations', min_value=1),
        )


def _z_to(u: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) rotating +z onto the unit vector ``u`` (half-way form)."""
    z = np.array([0.0, 0.0, 1.0])
    q = np.concatenate([[1.0 + float(z @ u)], np.cross(z, u)])
    norm = np.linalg.norm(q)
    if norm < 1e-9:  # u = -z: any half turn about a horizontal axis
        return np.array([0.0, 1.0, 0.0, 0.0])
    return q / norm


def _rod_inertia(mass_kg: float, length_m: float) -> str:
    transverse = mass_kg * (_TRANSVERSE_GYRATION * length_m) ** 2
    axial = mass_kg * (_AXIAL_GYRATION * _LIMB_RADIUS_M) ** 2
    return _vec([transverse, transverse, axial])


def build_mjcf(geometry: PlatformGeometry, options: MujocoModelOptions | None = None) -> str:
    """MJCF text of the 6-SPS platform of ``geometry`` at its home pose.

    The compiled model's reference configuration (``qpos0``) is the assembled home pose:
    ball joints at identity, slides at 0, the plate at ``(0, 0, home_height_m)``. See the
    module docstring for the bodies, joints and constraints.

    Parameters
    ----------
    geometry : PlatformGeometry
        Joint centres ``a_i`` (base frame) and ``b_i`` (platform frame), home height.
    options : MujocoModelOptions, optional
        Physics options (default: :class:`MujocoModelOptions` defaults).

    Returns
    -------
    str
        The MJCF document.

    Raises
    ------
    TypeError
        ``geometry`` is not a PlatformGeometry (build it with ``from_params``, which
        validates the layout).
    """
    if not isinstance(geometry, PlatformGeometry):
        raise TypeError(
            f'geometry must be a PlatformGeometry (validated), got {type(geometry).__name__}'
        )
    opt = MujocoModelOptions() if options is None else options
    a = np.asarray(geometry.base_joints_m)
    b = np.asarray(geometry.platform_joints_m)
    home = np.array([0.0, 0.0, geometry.home_height_m])

    root = ET.Element('mujoco', model='smc_stewart_6sps')
    ET.SubElement(root, 'compiler', angle='radian', autolimits='true')
    option = ET.SubElement(
        root,
        'option',
        timestep=_num(opt.timestep_s),
        gravity=_vec([0.0, 0.0, -opt.gravity_m_s2]),
        integrator='implicitfast',
        solver='Newton',
        tolerance=_num(opt.solver_tolerance),
        iterations=str(opt.solver_iterations),
        cone='elliptic',
    )
    ET.SubElement(option, 'flag', contact='disable')
    default = ET.SubElement(root, 'default')
    ET.SubElement(
        default,
        'equality',
        solref=_vec([opt.solref_timeconst_s, opt.solref_dampratio]),
        solimp=_vec(opt.solimp),
    )
    ET.SubElement(default, 'geom', contype='0', conaffinity='0', group='1')
    ET.SubElement(default, 'site', size='0.004', group='2')

    world = ET.SubElement(root, 'worldbody')
    ET.SubElement(world, 'light', pos=_vec(home + [0.0, 0.0, 1.0]), dir='0 0 -1')
    base_radius = float(np.max(np.linalg.norm(a[:, :2], axis=1)))
    ET.SubElement(
        world,
        'geom',
        name='base',
        type='cylinder',
        size=_vec([base_radius + 2 * _LIMB_RADIUS_M, _PLATE_THICKNESS_M / 2]),
        pos=_vec([0.0, 0.0, -_PLATE_THICKNESS_M / 2]),
        rgba='0.4 0.4 0.45 1',
    )

    plate_radius = float(np.max(np.linalg.norm(b[:, :2], axis=1)))
    plate = ET.SubElement(world, 'body', name=PLATFORM_BODY, pos=_vec(home))
    ET.SubElement(plate, 'freejoint', name=PLATFORM_BODY)
    m = opt.payload_mass_kg
    disc = m * plate_radius**2
    # A disc of the plate's radius: I = m r^2 / 4 about x, y, m r^2 / 2 about z. Only the
    # dynamics see it; the statics depend on the mass and its centre alone.
    ET.SubElement(
        plate,
        'inertial',
        pos=_vec(opt.payload_com_m),
        mass=_num(m),
        diaginertia=_vec([disc / 4, disc / 4, disc / 2]),
    )
    ET.SubElement(
        plate,
        'geom',
        name='plate',
        type='cylinder',
        size=_vec([plate_radius + 2 * _LIMB_RADIUS_M, _PLATE_THICKNESS_M / 2]),
        rgba='0.2 0.5 0.8 0.8',
    )
    for i in range(N_LIMBS):
        ET.SubElement(plate, 'site', name=f'platform_joint{i + 1}', pos=_vec(b[i]))

    equality = ET.Element('equality')
    half_mass = opt.limb_mass_kg / 2
    for i in range(N_LIMBS):
        limb = b[i] + home - a[i]
        length = float(np.linalg.norm(limb))
        lower = ET.SubElement(
            world,
            'body',
            name=limb_name(i, 'lower'),
            pos=_vec(a[i]),
            quat=_vec(_z_to(limb / length)),
            gravcomp='1',
        )
        ET.SubElement(
            lower,
            'joint',
            name=limb_name(i, 'base'),
            type='ball',
            damping=_num(opt.joint_damping_n_m_s),
        )
        ET.SubElement(
            lower,
            'inertial',
            pos=_vec([0.0, 0.0, length / 4]),
            mass=_num(half_mass),
            diaginertia=_rod_inertia(half_mass, length / 2),
        )
        ET.SubElement(
            lower,
            'geom',
            type='cylinder',
            fromto=_vec([0.0, 0.0, 0.0, 0.0, 0.0, length / 2]),
            size=_num(_LIMB_RADIUS_M),
            rgba='0.8 0.6 0.2 1',
        )
        ET.SubElement(lower, 'site', name=limb_name(i, 'base_joint'), pos='0 0 0')
        upper = ET.SubElement(lower, 'body', name=limb_name(i, 'upper'), gravcomp='1')
        ET.SubElement(
            upper,
            'joint',
            name=limb_name(i, 'slide'),
            type='slide',
            axis='0 0 1',
            damping=_num(opt.joint_damping_n_m_s),
        )
        ET.SubElement(
            upper,
            'inertial',
            pos=_vec([0.0, 0.0, 3 * length / 4]),
            mass=_num(half_mass),
            diaginertia=_rod_inertia(half_mass, length / 2),
        )
        ET.SubElement(
            upper,
            'geom',
            type='capsule',
            fromto=_vec([0.0, 0.0, length / 2, 0.0, 0.0, length]),
            size=_num(0.6 * _LIMB_RADIUS_M),
            rgba='0.7 0.7 0.7 1',
        )
        ET.SubElement(upper, 'site', name=limb_name(i, 'tip'), pos=_vec([0.0, 0.0, length]))
        ET.SubElement(
            equality,
            'connect',
            name=limb_name(i, 'platform_joint'),
            site1=limb_name(i, 'tip'),
            site2=f'platform_joint{i + 1}',
        )
        ET.SubElement(
            equality,
            'joint',
            name=limb_name(i, 'length'),
            joint1=limb_name(i, 'slide'),
            polycoef='0 1 0 0 0',
        )
    root.append(equality)
    ET.indent(root)
    return ET.tostring(root, encoding='unicode') + '\n'


class MujocoPlatform:
    """The compiled model with the operations of the check: drive, settle, measure.

    Parameters
    ----------
    geometry : PlatformGeometry
    options : MujocoModelOptions, optional

    Attributes
    ----------
    model, data : mujoco.MjModel, mujoco.MjData
    xml : str
        The MJCF text the model was compiled from.
    model_home_lengths_m : ndarray (6,)
        Limb lengths at the reference configuration, measured from the compiled model's
        site positions (base joint to rod tip), not taken from our kinematics.

    Raises
    ------
    ImportError
        ``mujoco`` is not installed (it is an optional dependency).
    """

    def __init__(self, geometry: PlatformGeometry, options: MujocoModelOptions | None = None):
        import mujoco

        self._mj = mujoco
        self.options = MujocoModelOptions() if options is None else options
        self.geometry = geometry
        self.xml = build_mjcf(geometry, self.options)
        self.model = mujoco.MjModel.from_xml_string(self.xml)
        self.data = mujoco.MjData(self.model)
        obj = mujoco.mjtObj

        def ids(kind, part):
            return np.array(
                [mujoco.mj_name2id(self.model, kind, limb_name(i, part)) for i in range(N_LIMBS)]
            )

        self._length_eq = ids(obj.mjOBJ_EQUALITY, 'length')
        self._connect_eq = ids(obj.mjOBJ_EQUALITY, 'platform_joint')
        self._slide_dof = self.model.jnt_dofadr[ids(obj.mjOBJ_JOINT, 'slide')]
        self._base_site = ids(obj.mjOBJ_SITE, 'base_joint')
        self._tip_site = ids(obj.mjOBJ_SITE, 'tip')
        self._plate = mujoco.mj_name2id(self.model, obj.mjOBJ_BODY, PLATFORM_BODY)
        self._plate_dof = int(self.model.body_dofadr[self._plate])
        self._plate_reach_m = float(np.max(np.linalg.norm(geometry.platform_joints_m, axis=1)))
        mujoco.mj_forward(self.model, self.data)
        self.model_home_lengths_m = self.limb_lengths_m()

    @property
    def mujoco_version(self) -> str:
        """Version of the MuJoCo library in use."""
        return str(self._mj.mj_versionString())

    def reset(self) -> None:
        """Back to the home configuration at rest, slides commanded to zero elongation."""
        self._mj.mj_resetData(self.model, self.data)
        self.model.eq_data[self._length_eq, 0] = 0.0
        self._mj.mj_forward(self.model, self.data)

    @property
    def commanded_elongations_m(self) -> np.ndarray:
        """Slide targets (6,) of the ``limb<i>_length`` equalities (m from the home length)."""
        return np.array(self.model.eq_data[self._length_eq, 0])

    def command(self, elongations_m) -> None:
        """Set the six slide targets (m from the model's home lengths) at once."""
        self.model.eq_data[self._length_eq, 0] = np.asarray(elongations_m, dtype=float)

    def step(self, nstep: int = 1) -> None:
        """Advance ``nstep`` MuJoCo steps; the constraint forces are then those of the last
        step (computed at its start, with the targets commanded before it)."""
        self._mj.mj_step(self.model, self.data, nstep=nstep)

    def drive(self, elongations_m, ramp_steps: int) -> None:
        """Move the slide targets to ``elongations_m`` (6,) along a smoothstep in ``ramp_steps``.

        The ramp ``s = 3 tau^2 - 2 tau^3`` starts and ends at zero velocity, so the stiff
        constraints see no velocity step.
        """
        start = self.commanded_elongations_m
        goal = np.asarray(elongations_m, dtype=float)
        tau = np.arange(1, ramp_steps + 1) / max(ramp_steps, 1)
        path = start + (tau * tau * (3.0 - 2.0 * tau))[:, None] * (goal - start)
        for target in path:
            self.command(target)
            self._mj.mj_step(self.model, self.data)
        self.command(goal)

    def plate_joint_speed_m_s(self) -> float:
        """Bound on the speed of the plate's joint points: ``|v| + |omega| max|b_i|`` (m/s)."""
        qvel = self.data.qvel[self._plate_dof : self._plate_dof + 6]
        return float(np.linalg.norm(qvel[:3]) + np.linalg.norm(qvel[3:]) * self._plate_reach_m)

    def settle(
        self, min_steps: int, max_steps: int, chunk_steps: int, speed_tolerance_m_s: float
    ) -> tuple[int, bool]:
        """Step at least ``min_steps``, then in chunks until the plate is at rest.

        Returns
        -------
        steps : int
            Steps taken.
        settled : bool
            Whether :meth:`plate_joint_speed_m_s` fell below ``speed_tolerance_m_s`` within
            ``max_steps``.
        """
        mj = self._mj
        steps = min_steps
        if min_steps > 0:
            mj.mj_step(self.model, self.data, nstep=min_steps)
        while self.plate_joint_speed_m_s() > speed_tolerance_m_s and steps < max_steps:
            n = min(chunk_steps, max_steps - steps)
            mj.mj_step(self.model, self.data, nstep=n)
            steps += n
        mj.mj_forward(self.model, self.data)
        return steps, self.plate_joint_speed_m_s() <= speed_tolerance_m_s

    def plate_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Position (3,) of P (m) and rotation (3, 3) of the plate body, from MuJoCo's state."""
        position = np.array(self.data.xpos[self._plate])
        rotation = np.array(self.data.xmat[self._plate]).reshape(3, 3)
        return position, rotation

    def limb_lengths_m(self) -> np.ndarray:
        """Base joint to rod tip distances (6,) in the current state (m)."""
        sites = self.data.site_xpos
        return np.linalg.norm(sites[self._tip_site] - sites[self._base_site], axis=1)

    def _equality_rows(self, eq_id: int) -> np.ndarray:
        n = self.data.nefc
        return np.flatnonzero(
            (self.data.efc_type[:n] == self._mj.mjtConstraint.mjCNSTR_EQUALITY)
            & (self.data.efc_id[:n] == eq_id)
        )

    def constraint_residual(self) -> float:
        """Largest violation of any equality constraint (m): MuJoCo's ``efc_pos`` rows.

        The ``connect`` rows are the gaps between rod tips and plate joints, the ``joint``
        rows the slide errors; both in metres.
        """
        n = self.data.nefc
        rows = self.data.efc_type[:n] == self._mj.mjtConstraint.mjCNSTR_EQUALITY
        return float(np.max(np.abs(self.data.efc_pos[:n][rows]), initial=0.0))

    def limb_axial_forces_n(self) -> np.ndarray:
        """Axial force (6,) each slide's length constraint carries (N), positive pushing.

        The ``joint`` equality acts on the slide coordinate alone with Jacobian +1, so its
        constraint force is the force the limb's actuator would exert to hold the length:
        positive extends the limb and pushes the plate, the sign of ``F = J^-T w``.
        """
        rows = [self._equality_rows(int(e)) for e in self._length_eq]
        return np.array([float(self.data.efc_force[r[0]]) for r in rows])

    def limb_lateral_forces_n(self) -> np.ndarray:
        """Force (6,) across each limb at its plate joint (N): the ``connect`` force minus its
        component along the limb. Zero for a two-force member; a check of that assumption."""
        sites = self.data.site_xpos
        axis = sites[self._tip_site] - sites[self._base_site]
        axis /= np.linalg.norm(axis, axis=1, keepdims=True)
        out = np.empty(N_LIMBS)
        for i, e in enumerate(self._connect_eq):
            force = np.array(self.data.efc_force[self._equality_rows(int(e))])
            out[i] = np.linalg.norm(force - (force @ axis[i]) * axis[i])
        return out
