"""Independent checks of our kinematics and statics against other tools.

:mod:`~smc_stewart.verification.mujoco_model` writes a MuJoCo model of the 6-SPS platform
from a :class:`~smc_stewart.core.geometry.PlatformGeometry`; :mod:`~smc_stewart.verification.
kinematics_check` drives it to our inverse-kinematics lengths and compares. ``mujoco`` is an
optional dependency: these modules import it only inside the functions that run MuJoCo.
"""
