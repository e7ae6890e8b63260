# CANopen back-end of the bridge (backend: canopen): per limb a CiA 402 drive for the
# ball-screw motor (cyclic synchronous torque mode, position actual from its encoder) and a
# CiA 401 analogue I/O channel for the piezo amplifier voltage and the tip sensor.
# Read by smc_stewart.hardware.canopen_layout.CanopenLayout.from_params; the drive
# simulator (smc_stewart.hardware.drive_simulator) reads the same keys. Times in seconds.
/**:
  ros__parameters:
    canopen:
      bus:
        # python-can interface and channel: virtual (in-process simulator), udp_multicast
        # (simulator in another process, host-local: TTL 0; the channel is then a multicast
        # group, see presets/canopen_external_simulator.yaml), socketcan, pcan, kvaser, ...
        interface: virtual
        channel: smc_stewart_can
        bitrate: 1000000              # nominal (arbitration) bit rate (bit/s)
        # CAN FD with bit-rate switching: classic CAN at 1 Mbit/s carries this frame layout
        # up to ~376 Hz only (19 frames per cycle); CAN FD 1/8 Mbit/s up to ~1150 Hz.
        fd: true
        data_bitrate: 8000000         # CAN FD data-phase bit rate (bit/s)
        # Share of the bus the cyclic traffic may take (SDO, heartbeat, EMCY and error
        # recovery use the rest); a rate above it is refused.
        max_utilisation: 0.8
        # udp_multicast only: IPv4 time-to-live / IPv6 hop limit. 0 keeps every frame on
        # this host (loopback delivery only).
        udp_hop_limit: 0
        # udp_multicast only: UDP port. On Linux every socket on this port sees every
        # group's frames, so two simulated rigs on one host need two ports.
        udp_port: 43113
      drives:
        # Node ID of the CiA 402 drive of limb 1..6 (1..127, all different).
        node_ids: [1, 2, 3, 4, 5, 6]
        # Motor rated current 0x6075, written at start (A): target torque 0x6071 is in
        # 1/1000 of it, so 0.01 A gives 10 uA per unit and +/-0.327 A of range (the plant
        # clips at plant.ball_screw.current_limit_a).
        rated_current_a: 0.01
        # Max torque 0x6072 (1/1000 of rated), written at start.
        max_torque_permille: 32000
      io:
        # Node ID of the CiA 401 I/O module serving limb 1..6 (1..127, different from every
        # drive). Limbs sharing a node use its channels 1, 2, ... in limb order.
        node_ids: [16, 16, 16, 16, 16, 16]
        # Scaling of analogue output 0x6412 (piezo amplifier command) and analogue input
        # 0x6402 (tip sensor), per count.
        voltage_v_per_count: 1.0e-6
        tip_m_per_count: 1.0e-10
      pdo:
        # Objects of the drive's RPDO1 and TPDO1 (index:subindex, hex). Controlword 6040 and
        # target torque 6071 must be in the RPDO, statusword 6041 and position actual 6064 in
        # the TPDO; more objects (e.g. 6077:00 torque actual) may be added and count in the
        # bus load.
        drive_rx: ['6040:00', '6071:00']
        drive_tx: ['6041:00', '6064:00']
        # Write the PDO mapping (and 0x6060, 0x6075, 0x6072, 0x1017) over SDO at start.
        configure_via_sdo: true
        transmission_type: 1          # synchronous, every SYNC
      sync:
        # backend: the back-end sends SYNC in advance() (lockstep and real time, one code
        # path); timer: canopen's SyncProducer thread sends SYNC at rate_hz and advance()
        # waits for the next complete set of TPDOs.
        producer: backend
        # Wall-clock time to wait for every TPDO of a SYNC before reporting it lost (all
        # limbs then hold). Generous for lockstep simulation on a loaded machine; on real
        # drives in real time, about two loop periods.
        pdo_timeout_s: 0.2
      heartbeat:
        producer_period_s: 0.1        # 0x1017 written to every node
        # A node silent this long puts all limbs on hold. Wall clock: generous, so that a
        # loaded machine running the simulator does not trip it; a lost TPDO is caught
        # within the cycle anyway (sync.pdo_timeout_s).
        consumer_timeout_s: 1.0
      timeouts:
        sdo_s: 1.0                    # SDO response timeout (start-up configuration)
        boot_s: 3.0                   # wait for each node's first heartbeat at start
        enable_s: 0.05                # CiA 402 walk to OPERATION ENABLED (simulated s)
      recovery:
        # While the bridge holds, reset faulted drives (CiA 402 transition 15), restart
        # nodes that left OPERATIONAL and re-enable them; motion still needs the explicit
        # /bridge/enable. false: a faulted drive stays in FAULT until the bridge restarts.
        fault_reset_in_hold: true
      simulator:
        # Start the drive simulator inside the bridge process (interface virtual only).
        # false: real drives, or `python -m smc_stewart.hardware.drive_simulator --params F`
        # with the bridge's parameter file F (presets/canopen_external_simulator.yaml).
        in_process: true
