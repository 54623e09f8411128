"""The raw recording layout (the data contract): constants, errors, meta/calib schema,
reader and writer. The plugin reads it; the simulator, importers and converter use it.

One folder per recording session::

    <recording>/
      meta.json          scene, lighting, drone model, camera pitch, rates, clock offset, versions
      calib.json         camera intrinsics + distortion, camera->platform and radar->platform
                         4x4 extrinsics, platform origin (WGS84)
      camera/<utc_ns>.jpg    colour frames
      radar/<utc_ns>.bin     float32 rows (x, y, z, v_r, snr, noise) in the TI radar frame
      flight_log.csv         the drone's DJI log in a real CSV export layout

Frames: the camera frame is OpenCV's (x right, y down, z forward); the radar frame is TI's
(x lateral, y boresight, z up); the platform frame is UTM-aligned (x east, y north, z up)
with its origin at the platform. Every error names the file and the field at fault.
"""
from .constants import DISTORTION_MODELS, FORMAT_VERSION, LIGHTINGS, RADAR_DIM, RADAR_FIELDS, SCENES
from .errors import RecordingError
from .geometry import transform_points, wrap_angle
from .metadata import Calibration, CameraCalib, RecordingMeta
from .reader import Recording, check_jpeg, list_recordings, load_json, read_jpeg, read_radar_file
from .writer import RecordingWriter, write_json

__all__ = ['FORMAT_VERSION', 'RADAR_FIELDS', 'RADAR_DIM', 'SCENES', 'LIGHTINGS',
           'DISTORTION_MODELS', 'RecordingError', 'RecordingMeta', 'CameraCalib', 'Calibration',
           'Recording', 'RecordingWriter', 'read_radar_file', 'read_jpeg', 'check_jpeg',
           'write_json', 'load_json', 'list_recordings', 'transform_points', 'wrap_angle']
