# Rate preset: the whole graph at 2 kHz (`--params config/presets/rate_2000hz.yaml`).
# The default gains are designed for 1 kHz: the SMC law (2.15) adds K (D s + (s(k) - s(k-1)) / Ts)
# per sample, so at twice the rate the piezo loops get twice the gain per sample and the micro
# loop and its observers are unstable (`smc-stewart design --rate 2000`: |pole| 1.29; the
# controllers refuse to start). Their K is scaled by 0.4 here (0.5 would keep the per-sample
# gain, but leaves the +30 % piezo-gain case with a negative phase margin); the macro loop and
# its observer are stable at 2 kHz unchanged. Check: `smc-stewart design --params <this>`.
# Simulated back-end: the CANopen bus of config/canopen.yaml carries at most 1151 Hz (CAN FD)
# and the bridge refuses a faster loop, saying so.
/**:
  ros__parameters:
    rate_hz: 2000.0
    plant:
      substeps: 2                     # 250 us sub-steps (333 us at 1 kHz with 3)
    control:
      micro:
        gain_k: 0.064                 # K (V s^2/m), 0.4 x the 1 kHz design
      micro_observer:
        gain_k: 0.24                  # K (N s^2/m), 0.4 x
      force_observer:
        gain_k: 0.24                  # K (N s^2/m), 0.4 x
