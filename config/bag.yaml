# Recording and replay (recorder and player nodes, smc-stewart record/play). ROS 2 parameter file.
/**:
  ros__parameters:
    bag:
      # MCAP chunk compression: zstd, lz4 or none.
      compression: zstd
      # A chunk is closed (compressed, indexed, written) when its uncompressed size passes this.
      chunk_size_bytes: 262144
      # Chunks reach the kernel at least this often [s]: the most a SIGKILL of the recorder loses.
      flush_period_s: 0.5
      # Start a new .mcap file past this size [bytes] / log-time span [s]; 0 = never.
      # The MCAP index of the open file (one entry per chunk and channel, about 5 % of the
      # file's size for this graph's topics) is held in memory until the file is closed:
      # splitting is what keeps a long recording's memory bounded (128 MiB: ~6 MB held).
      max_file_size_bytes: 134217728
      max_file_duration_s: 0.0
      # How often the recorder looks for new topics when recording all of them [s].
      discovery_period_s: 0.5
      # Subscription queue depth of the recorder (1 kHz topics: keep a second's worth).
      subscription_depth: 1000
      # true: publish time := receive time and messages of one receive time written in
      # (topic, sequence, bytes) order, so two lockstep (use_sim_time) runs give the same
      # messages with the same times in the same order.  false: publish time is the
      # middleware's send timestamp, as rosbag2 records it.
      deterministic: false
      # Player: history depth of the replay publishers.
      playback_depth: 100
      # Player: wait this long after creating publishers before the first message [s], so
      # subscribers in other processes are matched (discovery) and get the first messages.
      playback_delay_s: 0.5
      # Player with --wait-for-subscribers: longest wait for every topic to be matched [s].
      playback_wait_timeout_s: 10.0
      # Player: rate of /clock messages with --clock [Hz] (one per message at most).
      clock_rate_hz: 1000.0
