# Piezo hysteresis preset: a Coleman-Hodgdon loop as wide as the thesis reports (Sec. 3.1:
# "usually 15-20 % of the output"). Table 3.1 taken literally (a_h = 5, b_h = 4.5 uF,
# alpha_h = 1.8 /V) gives ~0.1 % for a quasi-static 0-100 V sine; the width is set by
# b_h / a_h and alpha_h. These values give 18.9 % (span 19.3 um), see
# smc_stewart.core.hysteresis.quasi_static_loop_width.
# With a loop this wide the nominal piezo model's offset changes faster as the voltage moves, so
# the tip-aided nut estimate allows it to drift faster (control.macro.tip_aided.drift_m_per_s).
/**:
  ros__parameters:
    plant:
      piezo:
        hysteresis_a_f: 5.0e-6         # a_h (F), as Table 3.1 read in uF
        hysteresis_b_f: 2.25e-6        # b_h (F)
        hysteresis_alpha_per_v: 0.03   # alpha_h (1/V)
    control:
      macro:
        tip_aided:
          drift_m_per_s: 1.0e-6
