# The CAN side of the robot for `--plant hw --hw canopen://CHANNEL` and `canopen+virtual://CHANNEL`
# (vtfic.hw.cia402.CanConfig documents every key, with its unit and range).  The real cylinders'
# CAN layout is not known: copy this file, change what your drives use, and pass it with --hw-config.
interface: socketcan          # python-can interface of a real bus
bitrate: 1000000              # [bit/s], classic CAN
master_node_id: 127           # the host (its heartbeat; the drives consume it)
leg_node_ids: [1, 2, 3, 4, 5, 6]   # one CiA 402 drive per leg: LF LM LH RH RM RF
imu_node_id: 16
force_object: 0x2000          # INTEGER32 foot force, manufacturer-specific
imu_objects: {roll: 0x2100, pitch: 0x2101, roll_rate: 0x2102, pitch_rate: 0x2103, height: 0x2104, speed: 0x2105,
              f_x: 0x2106, f_y: 0x2107, f_z: 0x2108}   # f: the accelerometer's specific force, INTEGER16
units:                        # SI value of one count
  velocity: 1.0e-6            # [m/s]  0x60FF target velocity, 0x606C velocity actual
  position: 1.0e-6            # [m]    0x6064 position actual (the foot's height under the hip)
  force: 1.0e-3               # [N]
  angle: 1.0e-6               # [rad]
  rate: 1.0e-6                # [rad/s]
  length: 1.0e-6              # [m]
  speed: 1.0e-6               # [m/s]
  acceleration: 2.0e-3        # [m/s²] the IMU's specific force (INTEGER16: ±65 m/s²)
heartbeat_ms: 10              # every node's producer time (0x1017) [ms]
heartbeat_timeout_ms: 50      # a node silent this long is lost, host side and drive side (0x1016) [ms]
quick_stop_option: 6          # 0x605A: ramp down, stay in QUICK STOP ACTIVE
state_timeout_s: 2.0          # set-up: time allowed for one state change [s]
allow_overload: false         # refuse a real bus whose cycle does not fit the control period
