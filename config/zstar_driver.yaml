# zstar_driver: every parameter with its default (docs/zstar.md).
/**:
  ros__parameters:
    port: /dev/ttyACM0          # read-only: device path, udev symlink, pty or pyserial URL
    baud: 115200                # read-only: ignored by the USB CDC stick
    rate_hz: 20.0               # polling rate = sample rate (1.0 .. 1000.0), runtime-tunable
    g_range: 4.0                # read-only: 1.5, 2.0, 4.0 or 6.0; sent with g, checked with G
    frame_id: accel_link        # read-only: header.frame_id of accel/raw
    read_timeout_s: 0.03        # wait for one answer; capped at 0.9 / rate_hz, except use_sim_time
    reconnect_backoff_s: 0.1    # first retry delay; doubles up to 1.0 s
    poll_command: V             # read-only: V (6-byte samples) or v (8 bytes, buttons)
    answer_horizon_s: 0.3       # read-only: after an unclean answer, no poll until quiet this long
    frozen_warn_s: 600.0        # identical samples on every axis this long: WARN "samples frozen" (a stuck stick)
