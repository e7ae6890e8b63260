# Fine-positioning preset (dual stage): quieter holding and slow moves at the cost of fast
# ones. The 1 nm tip sensor's quantisation and noise reach the nut through the macro
# disturbance observer (its SMC reacts to the second difference of the nut estimate) and the
# piezo through the feed-forward; a lower observer gain keeps the bristle-held nut stiller
# and a lower tracker bandwidth averages more of the noise, but both follow the fast moves'
# macro errors later. `smc-stewart bench tracking --params` this file, against the defaults:
# platform p_x 50 um 1.76 nm (defaults 2.41), 20.9x better than single stage (15.3x); limb
# 1.5 mm sigmoid 11.3 nm (5.4). Same nominal design otherwise; the +/-30 % plant presets on
# top keep every dual-stage row within 1.35x, and `smc-stewart design` finds the observer's
# margins wider (15.2 dB / 43.1 deg against 9.1 dB / 39.4 deg).
/**:
  ros__parameters:
    control:
      macro_observer:
        gain_k: 400.0                 # K (N s^2/m), default 800
      micro:
        feedforward_filter_hz: 10.0   # alpha-beta tracker bandwidth (Hz), default 15
