# Sensor preset: the thesis's tip transducer (Sec. 7.2: SLVC, 1 um resolution) instead of
# the default 1 nm capacitive sensor. The encoder is unchanged (2048 counts/rev).
/**:
  ros__parameters:
    sensors:
      tip_resolution_m: 1.0e-6         # 1 um resolution (m)
      tip_noise_std_m: 1.0e-7          # rms noise before quantisation (m)
