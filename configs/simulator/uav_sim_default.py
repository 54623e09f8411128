# The full simulated dataset: the paper's sensor rates (camera 1920x1080 @ 30 fps, radar
# 20 Hz), 32 recordings (every scene x lighting x drone twice, pitch alternating) x 60 s.
_base_ = ['./_base_/scenes.py', './_base_/camera.py', './_base_/radar.py',
          './_base_/flight.py', './_base_/movers.py']

num_recordings = 32
duration_s = 60.0
camera_fps = 30.0
radar_hz = 20.0
key_hz = 5.0
image_size = (1920, 1080)
jpeg_quality = 90
scene_list = ['playground', 'rooftop']
lighting_list = ['sunny', 'cloudy', 'dusk', 'night']
drone_list = ['mavic3e', 'm350rtk']
pitch_list = [0.0, 30.0]
start_epoch_s = 1717225200        # 2024-06-01 07:00:00 UTC; whole seconds
recording_spacing_s = 3600        # distinct start per recording
# Timing: a ROS driver stamps on arrival: stamp = capture + latency + jitter (Gaussian sigma);
# the content is that of the capture time (docs/data_format.md "Timing")
camera_latency_s = 0.06           # (estimate) exposure + USB transfer + driver, Azure Kinect
camera_jitter_s = 0.5e-3          # (estimate) small: the driver smooths host arrival stamps
radar_latency_s = 0.04            # (estimate) frame processing + UART transfer, IWR6843AOP
radar_jitter_s = 2.0e-3           # (estimate) UART transfer varies with the point count
write_empty_sweeps = False        # the TI ROS 2 driver publishes only non-empty clouds
split = None                      # train | val | test: meta.json extra.split (or --split)
hide_clock_offset = False         # True: meta.json clock_offset_s = null (truth in extra)
summary_range_bands = (0.0, 10.0, 20.0, 30.0)
log = dict(clock_offset_range_s=(-0.3, 0.3))   # drone clocks drift from NTP a little
