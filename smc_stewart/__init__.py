"""smc_stewart: discrete-time sliding-mode control of a dual-stage 6-dof Stewart platform."""

__version__ = '0.1.0'
