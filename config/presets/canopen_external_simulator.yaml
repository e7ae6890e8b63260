# CANopen through the drive simulator in its own process on this host. The bridge and the
# simulator read the bus (interface, channel, UDP port) from this same file, so they meet on
# the same multicast group and port. Start the simulator first, then the graph:
#   python -m smc_stewart.hardware.drive_simulator --params config/presets/canopen_external_simulator.yaml
#   smc-stewart launch --lockstep --params config/presets/canopen_external_simulator.yaml
# The frames stay on this host (canopen.bus.udp_hop_limit 0, config/canopen.yaml). Two rigs
# on one host need two canopen.bus.udp_port values.
/**:
  ros__parameters:
    backend: canopen                  # the bridge drives CANopen nodes (here the simulator's)
    canopen:
      bus:
        interface: udp_multicast      # python-can's UDP multicast bus: CAN frames between processes
        channel: '239.74.163.2'       # IPv4 multicast group (239.0.0.0/8: administratively scoped)
      simulator:
        in_process: false             # the drives are the separate simulator process
      # Wall-clock timeouts for two processes sharing a loaded machine in lockstep.
      timeouts:
        sdo_s: 2.0                    # SDO response timeout at start (s)
        boot_s: 5.0                   # wait for each node's first heartbeat at start (s)
      sync:
        pdo_timeout_s: 2.0            # wait for every TPDO of a SYNC (s)
      heartbeat:
        consumer_timeout_s: 2.0       # a node silent this long holds every limb (s)
