# egoflow live — the paper's setup: Raspberry Pi 3, camera v2 in its 2x2-binned 1640x1232 mode,
# centre square scaled to 480x480 at 30 fps (raspivid, legacy OS; see egoflow-pi.sh), an L3GD20H
# gyro at 0x6B on I2C bus 1, a MaxBotix HRLV-EZ4 on the UART (through an inverter, or its TTL
# variant). Run:  egoflow live --config egoflow.yaml   (Ctrl-C or SIGTERM stops it cleanly)

camera:
  calibration: /etc/egoflow/camera.yaml   # from OpenCV's calibration sample at 480x480 (f ~ 530 px)
  # vehicle body FRD -> camera axes, for MAVLink (docs/mavlink.md): looking down, the image's up
  # towards the vehicle's front, so that the autopilot's SENS_FLOW_ROT / FLOW_ORIENT_YAW stay 0
  camera_R_body: [0, 1, 0, -1, 0, 0, 0, 0, 1]

motion:
  # The legacy OS's raspivid; on today's Pi OS egoflow-pi.sh starts rpicam-vid and passes
  # --motion rpicam:/run/egoflow/video:/run/egoflow/pts (docs/live.md).
  source: raspivid:/run/egoflow/vectors:/run/egoflow/pts
  pts_clock: arrival                      # rpicam-vid and raspivid count their times from their own start

gyro:
  source: i2c:/dev/i2c-1:0x6b
  rate_hz: 200                            # 100, 200, 400, 800
  bandwidth_hz: 70                        # the nearest cut-off the rate offers
  full_scale_dps: 245                     # 245, 500, 2000
  calibrate_s: 2                          # bias at start: keep the vehicle still (then the prior, recorded)
  # gyro axes -> camera axes (x right, y down, z along the optical axis): board mounted with
  # its x along the image's x and its z towards the ground
  camera_R_gyro: [1, 0, 0, 0, 1, 0, 0, 0, 1]
  time_offset_s: 0                        # camera clock = gyro clock + offset
  # A known calibration (what the gyro reads at rest, deg/s in its own axes, and its sigma): the
  # bias filters' prior, which the vision yaw cannot pull away. Both keys or neither.
  # bias_dps: [0.12, -0.30, 0.05]
  # bias_sigma_dps: 0.02

range:
  source: serial:/dev/ttyAMA0             # or pwm:gpiochip0:17:27 (pulse width on 17, trigger on 27)
  min_m: 0.30                             # the sensor's minimum: shorter readings are not heights
  max_m: 5.00                             # readings at or beyond it mean no echo (HRLV-EZ4: 5000 mm)

attitude:
  source: none                            # an autopilot's roll/pitch would go here

output:
  csv: stdout                             # stdout, none or a file
  udp: none                               # e.g. 192.168.1.10:14600: one CSV line per frame
  sinks: []                               # more outputs by URI, e.g. [csv:/var/log/egoflow.csv, udp:HOST:PORT]
  mavlink: none                           # serial:/dev/ttyAMA0:921600, udp:HOST:PORT, file:PATH, or
                                          # udpin:127.0.0.1:14550 (bind to the autopilot link's address,
                                          # not 0.0.0.0: anyone on that network could be the autopilot)
  mavlink_profile: all                    # px4, ardupilot or all (docs/mavlink.md)
                                          # gyro/range/attitude source "mavlink": the autopilot's, on this link
  mavlink_signing_key: none               # or a file (mode 600): a passphrase or hex:<64 digits>; sign
                                          # everything, take only signed packets (docs/mavlink.md)
  mavlink_signing_link_id: 0
  mavlink_signing_timestamp_file: /var/lib/egoflow/mavlink.timestamp  # kept across restarts
  status: auto                            # a status line on a terminal

mavlink:
  # The autopilot: the first autopilot HEARTBEAT's system id unless set; its component (1: AUTOPILOT1).
  # autopilot_system_id: 1
  autopilot_component_id: 1

record:
  dir: none                               # or a directory: the whole run as a recording

estimator:
  model: se2
  float: true                             # single precision, as on the Pi (= single_precision)
  # Every option of the one table replay's flags (--name-with-dashes) and Python's keywords
  # (egoflow.estimator_options()) are made from, by its name; the fit's, with their defaults:
  # dequantise: true                      # rounded vectors (raspivid) fitted as their 2-px intervals
  # ground_tilt: true                     # the ground's residual tilt fitted with the motion
  # slope_sigma_deg: 0.29                 # prior sigma of the ground slope
  # vector_sigma_px: 0.25                 # the encoder's vector error: initial value...
  # learn_vector_sigma: true              # ...then learnt from the data
  # plain_fit_guard: true                 # plain least squares where the interval model is not supported
  # stationary: true                      # still vehicle: velocity 0, gyro bias from the gyro
  # yaw_sigma_floor_rad: 0                # floor on the per-frame sigma of the vision yaw
