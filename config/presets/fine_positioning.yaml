# Fine-positioning preset: since 2026-12-18 these are the defaults (config/limb.yaml:
# control.macro_observer.gain_k 400, control.micro.feedforward_filter_hz 10), so this file
# changes nothing; it is kept so that command lines and launch files naming it keep working.
# The former defaults, for fast long limb moves: presets/fast_moves.yaml.
/**:
  ros__parameters:
    control:
      macro_observer:
        gain_k: 400.0                 # K (N s^2/m), the default
      micro:
        feedforward_filter_hz: 10.0   # alpha-beta tracker bandwidth (Hz), the default
