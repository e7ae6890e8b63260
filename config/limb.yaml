# Dual-stage limb: plant model, sensors and controller gains (ROS 2 parameter file format).
# Read by smc_stewart.core.dual_stage_limb.DualStageLimbPlant.from_params (plant., sensors.)
# and smc_stewart.core.dual_stage.make_limb_controller (control., nominal plant.).
# SI units; each key names its unit. plant.environment.* take one number (all limbs) or a
# list of six; every other key is one value for all six limbs.
/**:
  ros__parameters:
    plant:
      # Sub-steps of the plant integration per loop period (exact ZOH piezo, semi-implicit
      # LuGre); 3 at 1 kHz gives 333 us sub-steps.
      substeps: 3
      piezo:
        mass_kg: 9.24e-4              # m_p, Table 3.1
        damping_n_s_per_m: 685.0      # c_p, Table 3.1
        stiffness_n_per_m: 8.0e+6      # k_p, Table 3.1
        transducer_n_per_v: 3.9       # T_em, Table 3.1
        capacitance_f: 2.4e-6         # C_e, Table 3.1 (2.4 uF)
        # Coleman-Hodgdon (3.12)-(3.14): Table 3.1 a_h = 5, b_h = 4.5 read as uF (uC/V),
        # alpha_h = 1.8 in 1/V. Loop width of a 0-100 V sine: ~0.1 % (see hysteresis.py);
        # presets/thesis_hysteresis.yaml gives 15-20 %.
        hysteresis_a_f: 5.0e-6
        hysteresis_b_f: 4.5e-6
        hysteresis_alpha_per_v: 1.8
        voltage_min_v: 0.0            # amplifier range (V); 0-100 V ~ 0-26 um extension
        voltage_max_v: 100.0
      ball_screw:
        rotor_inertia_kg_m2: 4.0e-8   # motor rotor + gearhead input (Faulhaber 2232 class)
        torque_constant_nm_per_a: 0.0134   # K_T (N m/A), Faulhaber 2232 012SR class
        gear_ratio: 29.64             # gearhead (PI M-235.5DG class)
        lead_m: 1.0e-3                # ball-screw lead (m/rev)
        efficiency: 0.8               # gearhead + screw efficiency
        carriage_mass_kg: 0.2         # translating parts (kg)
        current_limit_a: 0.3          # amplifier current limit (A), ~600 N
        stroke_m: 0.025               # 25 mm stroke, centred on 0 (Sec. 7.2)
      friction:                       # LuGre (Canudas de Wit 1995), at the nut (N, m, s)
        sigma0_n_per_m: 3.0e+7         # bristle stiffness: pre-sliding ~1.5 um
        sigma1_n_s_per_m: 2.0e+5       # bristle damping (~0.5 of critical with m_m)
        sigma2_n_s_per_m: 3.0e+4       # viscous friction
        coulomb_n: 30.0               # F_c
        static_n: 45.0                # F_s (break-away)
        stribeck_velocity_m_s: 5.0e-5 # v_s
      environment:                    # contact against the tip (4.17), 0 = none
        stiffness_n_per_m: 0.0        # K_ext (N/m)
        damping_n_s_per_m: 0.0        # B_ext (N s/m)
        contact_m: 0.0                # tip position where the contact starts (m)
      perturbation:                   # true plant / nominal (robustness studies); 1 = nominal
        mass_scale: 1.0
        friction_scale: 1.0
        piezo_gain_scale: 1.0
    sensors:
      encoder_counts_per_rev: 2048    # motor encoder (Sec. 7.2): 16.5 nm of nut per count
      tip_resolution_m: 1.0e-9        # capacitive tip sensor, 1 nm resolution
      tip_noise_std_m: 3.0e-10        # its white noise, rms (m)
    control:
      # Samples between computing a command and the plant applying it (ROS graph: 1).
      transport_delay_samples: 1
      # SMC (2.15)/(4.6): s = de + C e, u(k) = u(k-1) + K (D s + (s(k) - s(k-1)) / Ts).
      # Designed for rate_hz = 1000 with one sample of delay (`smc-stewart design`).
      macro:                          # ball-screw loop, output motor current (A)
        c_per_s: 50.0                 # C (1/s)
        d_per_s: 50.0                 # D (1/s)
        gain_k: 0.104                 # K (A s^2/m) = K~ m_N / K_N with K~ = 0.15 (2.14)
        derivative: backward          # backward (2.16) | filtered
        derivative_filter_hz: 0.0     # first-order filter corner when filtered (Hz)
        # Nut position fed to the SMC modes' macro loop and piezo observer (encoder_estimate.py):
        # tip_aided = tip sensor minus the nominal piezo model, its offset pinned by the count
        # crossings, kept within the count (dual stage; single stage uses interval);
        # interval = the macro observer's prediction kept within the encoder count;
        # raw = the count itself (one-count steps; the nut then hunts at rest).
        encoder_estimate: tip_aided
        tip_aided:
          drift_m_per_s: 1.0e-8       # how fast the piezo model's offset may change (m/s)
          margin_m: 1.0e-9            # tip sensor quantisation + noise per reading (m)
      macro_observer:                 # SMC disturbance observer (4.2)-(4.9) on m_N, K_N
        c_per_s: 100.0
        d_per_s: 100.0
        # K (N s^2/m). Lower keeps the bristle-held nut stiller under the tip sensor's noise,
        # higher rejects a fast move's friction sooner (presets/fast_moves.yaml: 800);
        # the choice: docs/decisions/observer_defaults.md.
        gain_k: 400.0
        derivative: backward
        derivative_filter_hz: 0.0
        alpha: 1.0                    # compensation gain of (4.9)
      micro:                          # piezo loop, output voltage (V)
        c_per_s: 2000.0
        d_per_s: 2000.0
        gain_k: 0.16                  # K (V s^2/m)
        derivative: backward
        derivative_filter_hz: 0.0
        centre_m: 1.0e-5              # piezo extension held at rest in dual-stage mode (m)
        # Feed-forward of the piezo (5.4): the nominal piezo inverse of the macro stage's
        # tracking error r - q_1 when the voltage acts. `measured`: from the tip-aided nut
        # estimate through an alpha-beta tracker (alpha_beta.py); `model`: from the macro
        # observer's free-mass prediction (4.2), which lags the friction's break-away.
        feedforward: true
        feedforward_source: measured  # measured | model
        # Alpha-beta tracker bandwidth (Hz): lower averages more of the tip sensor's noise
        # (holding, slow moves), higher follows the macro errors of fast moves
        # (presets/fast_moves.yaml: 15); docs/decisions/observer_defaults.md.
        feedforward_filter_hz: 10.0
        # After a (re)start the piezo's centre moves from where the piezo stands to centre_m
        # along a quintic over this time (s), the nut with it (the macro target); 0 = a step
        # (the nut then runs at its current limit and the tip error at start-up is ~40x larger).
        recentre_s: 0.3
        nominal_branch_gain: true     # nominal T_em times the hysteresis branch gain a/(C_tot + a)
      micro_observer:                 # SMC disturbance observer on m_p, c_p, k_p, T_em
        c_per_s: 2000.0
        d_per_s: 2000.0
        gain_k: 0.6                   # K (N s^2/m)
        derivative: backward
        derivative_filter_hz: 0.0
        alpha: 1.0
      force_observer:                 # (4.14)-(4.16) on the hysteresis model
        c_per_s: 2000.0
        d_per_s: 2000.0
        gain_k: 0.6                   # K (N s^2/m)
        derivative: backward
        derivative_filter_hz: 0.0
      single_stage:
        feedback: encoder             # sensor of the ball-screw loop in single-stage modes (or tip)
        voltage_v: 0.0                # piezo voltage held in single-stage modes (V)
      pid:                            # baseline; equal to the SMC law's PID form (same bandwidth)
        macro:
          kp: 1.04e+4                 # A/m   = K (C + D) / Ts
          ki: 2.6e+5                  # A/(m s) = K C D / Ts
          kd: 104.0                   # A s/m = K / Ts
          derivative_filter_hz: 0.0
        micro:
          kp: 6.4e+5                  # V/m
          ki: 6.4e+8                  # V/(m s)
          kd: 160.0                   # V s/m
          derivative_filter_hz: 0.0
