# The demo: the thesis's platform experiment (Sec. 7.3, Figs. 7.4-7.11) in lockstep
# simulation: sigmoid references of p_x, every other coordinate held at home.
/**:
  ros__parameters:
    demo:
      # Successive p_x goals (m, relative to home): out to 0.2 mm and back, 0.1 mm and
      # back, 50 um and back.
      px_targets_m: [2.0e-4, 0.0, 1.0e-4, 0.0, 5.0e-5, 0.0]
      # Duration of each sigmoid move (s): the trajectory node's minimum move duration.
      move_duration_s: 1.0
      # Rest between the end of one move and the start of the next (s).
      dwell_s: 0.5
      # Simulated time before the first move starts (s), and after the last one ends. The
      # lead-in covers the dual stage's piezo re-centring (control.micro.recentre_s, 0.3 s).
      lead_in_s: 0.5
      settle_s: 0.3
      # Wall-clock limits: graph start-up (s) and the whole run (s).
      startup_timeout_s: 60.0
      run_timeout_s: 900.0
