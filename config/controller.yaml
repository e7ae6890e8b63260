# Limb controller node (one per limb) (ROS 2 parameter file format). Gains and the nominal
# plant are in limb.yaml.
/**:
  ros__parameters:
    limb: 1                           # which limb this node controls, 1..6
    # dual_stage (= smc_dob_dual), single_stage (= smc_dob_single), pid (= pid_dual),
    # smc_dob_dual, smc_dob_single, pid_dual, pid_single
    mode: dual_stage
    diagnostics_period_s: 1.0         # /diagnostics publishing period (s, wall clock)
    reference_timeout_s: 0.05         # real time: warn when the newest reference is older (s)
    # Real time: a state sample older than this many periods on arrival is dropped (the
    # process fell behind; a command for it would act on the past). Lockstep never drops.
    stale_sample_periods: 2
