# Independent check of the kinematics and payload statics with MuJoCo (issue 9):
# `smc-stewart verify-kinematics`, smc_stewart.verification. ROS 2 parameter file format,
# SI units. The geometry comes from config/platform.yaml, the trajectory profile and
# limits from its `trajectory.*` keys and `rate_hz` (system.yaml).
/**:
  ros__parameters:
    verification:
      model:
        # Integration step of the MuJoCo model (s). The constraint sag under load scales
        # with its square (about 1e-9 m at 1e-4 s with the payload below).
        timestep_s: 1.0e-4
        # Gravity along -z of frame `base` (m/s^2); 0 checks the pure kinematics unloaded.
        gravity_m_s2: 9.80665
        # Plate + payload, one rigid body (kg), and its centre of mass in the platform frame
        # from P (m). Deliberately off-centre so the moment terms of F = J^-T w are exercised.
        payload_mass_kg: 2.0
        payload_com_m: [0.02, -0.01, 0.05]
        # Mass of each limb (kg); gravity-compensated, so the limbs are two-force members in
        # statics as the Jacobian statics assume (they keep their inertia).
        limb_mass_kg: 0.1
        # Viscous damping of the ball and slide joints (N m s/rad, N s/m); zero force at rest.
        joint_damping_n_m_s: 0.01
        # MuJoCo solref (time constant s, damping ratio) and solimp (dmin, dmax, width m,
        # midpoint, power) of every equality constraint. The time constant must be at least
        # twice the step; dmax = 0.9999 is MuJoCo's stiffest.
        solref_timeconst_s: 2.0e-4
        solref_dampratio: 1.0
        solimp: [0.9999, 0.9999, 0.001, 0.5, 2.0]
        # Newton constraint solver tolerance and iteration cap.
        solver_tolerance: 1.0e-14
        solver_iterations: 100
      settle:
        # Steps over which the slide targets ramp (smoothstep) from one pose's lengths to
        # the next, then the least and most steps to hold them while the plate comes to
        # rest, checked every `chunk_steps`.
        ramp_steps: 100
        min_hold_steps: 100
        max_hold_steps: 20000
        chunk_steps: 50
        # At rest: |v| + |omega| max|b_i| of the plate below this (m/s).
        speed_tolerance_m_s: 1.0e-9
      poses:
        # Random poses (uniform, seeded), kept only when our reachability check accepts
        # them: translation from home up to these (m, per axis x, y, z), REP-103 roll,
        # pitch, yaw up to these (rad).
        count: 20
        seed: 0
        max_translation_m: [0.006, 0.006, 0.004]
        max_rotation_rad: [0.03, 0.03, 0.05]
      trajectories:
        # The thesis's ADAMS trajectories (section 6.5.1, Figures 6.4-6.11): P moves
        # 20 mm in x, then 10 mm in x and y, every other coordinate held, from home.
        # Names, and three displacements (m, x y z) per name.
        names: [x_20mm, xy_10mm]
        displacements_m: [0.020, 0.0, 0.0, 0.010, 0.010, 0.0]
        # Samples taken along each move (evenly in time, both ends included).
        samples: 21
        # Point-to-point profile ('sigmoid', the thesis's, or 'quintic').
        profile: sigmoid
      tolerance:
        # Verdict of the command (exit 1 when any is exceeded); the model above meets them
        # with a margin (`smc-stewart verify-kinematics`).
        position_m: 2.0e-8
        orientation_rad: 5.0e-8
        constraint_residual_m: 1.0e-8
        force_relative: 5.0e-7
