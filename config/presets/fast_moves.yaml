# Fast-moves preset (dual stage): the defaults before 2026-12-18, for long fast limb moves at
# the cost of holding and slow fine moves. A higher macro observer gain rejects the friction
# of a fast move sooner and a higher tracker bandwidth follows its macro errors sooner, but
# both pass more of the 1 nm tip sensor's noise to the nut and the piezo.
# `smc-stewart bench tracking --params` this file, against the defaults: limb 1.5 mm sigmoid
# 5.4 nm (defaults 11.3), platform p_x 50 um 2.41 nm (1.76), 15.3x better than single stage
# (20.9x); observer margins 9.1 dB / 39.4 deg (15.2 dB / 43.1 deg, `smc-stewart design`).
/**:
  ros__parameters:
    control:
      macro_observer:
        gain_k: 800.0                 # K (N s^2/m), default 400
      micro:
        feedforward_filter_hz: 15.0   # alpha-beta tracker bandwidth (Hz), default 10
