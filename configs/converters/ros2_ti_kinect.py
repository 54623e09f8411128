# ROS 2 bag (TI mmWave radar + Azure Kinect) -> raw recording layout (docs/ros2_import.md).
# Every number the importer / bag writer uses lives here; override with --cfg-options k=v.

# ---------------------------------------------------------------- topics (drivers' defaults)
topics = dict(
    radar='/ti_mmwave/radar_scan_pcl',              # sensor_msgs/msg/PointCloud2
    image='/rgb/image_raw',                         # sensor_msgs/msg/Image (bgra8 by default)
    compressed_image='/rgb/image_raw/compressed',   # sensor_msgs/msg/CompressedImage (JPEG)
    camera_info='/rgb/camera_info',                 # sensor_msgs/msg/CameraInfo
)
# when a bag holds both image topics, the first of these present is imported (the other is
# counted as ignored in the summary)
image_preference = ['compressed_image', 'image']

# message definitions for bags that carry none (rosbags.typesys.Stores member)
typestore = 'ROS2_HUMBLE'

# ---------------------------------------------------------------- radar PointCloud2
# PointCloud2 field names, looked up by name; x, y, z are required, the first present name
# of each list is used for the optional columns
radar_fields = dict(x='x', y='y', z='z', velocity=['velocity', 'doppler'],
                    snr=['intensity', 'snr'])
# values of recording columns that the bag does not carry. read_radar_file rejects non-finite
# values, so a missing velocity is written as 0.0 (a static point: the converter keeps it,
# the Doppler feature is then uninformative) and flagged in meta.json extra.import
fill_values = dict(v_r=0.0, snr=0.0, noise=0.0)
# axes of the bag's points: 'ros' (x forward = TI boresight, y left, z up; the TI ROS 2
# driver) or 'ti' (already x right, y boresight, z up). Rows map a bag point to the
# recording's TI radar frame: p_ti = M @ p_bag.
radar_axes = 'ros'
axes_to_ti = dict(
    ros=[[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]],
    ti=[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
)
# points with a non-finite x, y, z (or an optional column) are dropped and counted
drop_nonfinite_points = True

# ---------------------------------------------------------------- stamps
# 'header': the message header stamp (the sensor's), 'log': the bag's receive (log) time
stamp_source = 'header'
# header stamps below this many seconds since the epoch (broken or zero stamps of older
# drivers) fall back to the bag's log time; each fallback is counted (946684800 = 2000-01-01)
epoch_fallback_below_s = 946_684_800

# ---------------------------------------------------------------- images
# JPEG quality when a raw Image is encoded into camera/<stamp>.jpg
jpeg_quality = 95
# CompressedImage.format must contain one of these (lower case); the bytes are checked for
# JPEG start/end markers and a readable header before being written unchanged
jpeg_formats = ['jpeg', 'jpg', 'mjpg']
# bytes after the last JPEG end marker that are all zero (a driver's fixed-size buffer) are
# trimmed at most this long (counted); other trailing bytes make the image bad
max_jpeg_zero_padding = 1_048_576
# Image encodings decoded with numpy: name -> (channels, channel order to RGB)
image_encodings = dict(
    rgb8=(3, [0, 1, 2]), bgr8=(3, [2, 1, 0]), rgba8=(4, [0, 1, 2]), bgra8=(4, [2, 1, 0]),
    mono8=(1, [0, 0, 0]))

# ---------------------------------------------------------------- camera_info
# CameraInfo.distortion_model -> the recording's model; D lengths must match
# srcf_uav.recording.DISTORTION_MODELS (rational_polynomial 8, plumb_bob 5, none 0)
distortion_models = dict(rational_polynomial='rational_polynomial', plumb_bob='plumb_bob',
                         none='none')
# an empty distortion_model with an empty D is read as 'none'
empty_distortion_model = 'none'
# |K[0][1]| (skew) above this (px) is an error: the recording's camera has no skew
max_skew_px = 1e-6
# camera_info messages whose K/D/size differ from the first by more than this are counted
# ('camera_info_changed'); the first is used
camera_info_tolerance = 1e-9
# no camera_info in the bag: use the camera block of the --calib JSON instead (False: error)
camera_from_calib_if_missing = False

# ---------------------------------------------------------------- meta.json
# meta fields the user's --meta JSON must hold; camera_fps / radar_hz / log_hz may be left
# out: they are then estimated from the median stamp interval (bag) / the flight log
required_meta = ['scene', 'lighting', 'drone_model', 'camera_pitch_deg']

# ---------------------------------------------------------------- run / report
# skipped-message examples kept per reason in the summary
max_skip_examples = 5
show_progress = True

# ---------------------------------------------------------------- bag writer (write_bag)
writer = dict(
    bag_version=9,                       # rosbag2 format version (8 or 9)
    radar_frame_id='ti_mmwave_0',
    camera_frame_id='rgb_camera_link',
    # 'ti_ros2': x, y, z, intensity, velocity (float32, point_step 20);
    # 'legacy': x, y, z, intensity (older drivers, point_step 16)
    radar_layout='ti_ros2',
    radar_layouts=dict(ti_ros2=['x', 'y', 'z', 'intensity', 'velocity'],
                       legacy=['x', 'y', 'z', 'intensity']),
    image_encoding='bgra8',              # raw Image encoding (Azure Kinect default)
    compressed_format='jpeg',
)
