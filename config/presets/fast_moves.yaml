# Fast-moves preset (dual stage): for long fast limb moves, at the cost of holding and slow
# fine moves. A higher macro observer gain rejects the friction of a fast move sooner and a
# higher tracker bandwidth follows its macro errors sooner, but both pass more of the tip
# sensor's noise to the nut and the piezo. What it trades, measured by
# `smc-stewart bench tracking --params` this file: docs/decisions/observer_defaults.md.
/**:
  ros__parameters:
    control:
      macro_observer:
        gain_k: 800.0                 # K (N s^2/m), default 400
      micro:
        feedforward_filter_hz: 15.0   # alpha-beta tracker bandwidth (Hz), default 10
