"""Tiny synthetic recordings in the raw layout, for the converter tests.

A drone flies at constant velocity (and constant yaw rate) in the platform frame; the
factory writes meta/calib, tiny gray JPEGs, radar sweeps holding one point on the drone
(plus an optional clutter point) and an Airdata flight log without RTK noise. The log's
NED velocities and compass headings are relative to true north (geodesic azimuths through
pyproj.Geod, independently of the converter's grid handling), as in real DJI logs and the
simulator's; ``log_convention='literal'`` writes v_east = vx, heading = 90 deg - yaw.
Independent of the simulator.
"""
import io
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Optional, Sequence, Tuple

import numpy as np

from srcf_uav.recording import (Calibration, CameraCalib, RecordingMeta, RecordingWriter,
                                transform_points)
from srcf_uav_converters.dji_log_layouts import FlightLog
from srcf_uav_converters.dji_log_writer import write_airdata_csv
from srcf_uav_converters.drones import get_drone

NS = 1_000_000_000


@dataclass
class FactorySpec:
    name: str = 'rec0'
    scene: str = 'playground'
    lighting: str = 'sunny'
    drone_model: str = 'mavic3e'
    duration_s: float = 3.0
    t0_s: int = 1_700_000_000          # first camera frame, whole UTC second
    camera_fps: float = 30.0
    radar_hz: float = 10.0
    log_hz: Optional[float] = None      # None: the drone's own rate
    clock_offset_s: Optional[float] = 0.0   # written to meta.json (None -> null)
    true_offset_s: Optional[float] = None   # the log's real offset (None: = meta or 0)
    p0: Tuple[float, float, float] = (-3.0, 15.0, 2.0)   # body centre at t = 0 (platform)
    v: Tuple[float, float, float] = (2.0, 0.5, 0.1)      # m/s, platform frame
    yaw0: float = 2.9                   # rad, platform frame at t = 0
    yaw_rate: float = 0.2               # rad/s (crosses +-pi within a few seconds)
    origin: Tuple[float, float, float] = (22.30, 114.17, 10.0)   # lat, lon, alt (off the
    # zone's central meridian, so grid convergence matters)
    width: int = 64
    height: int = 48
    fx: float = 40.0
    fy: float = 40.0
    pitch_deg: float = 0.0
    cam_offset: Tuple[float, float, float] = (0.0, 0.0, 0.3)
    radar_offset: Tuple[float, float, float] = (0.05, 0.0, 0.1)
    radar_constant_db: float = 86.0
    drone_rcs_db: float = -13.0
    clutter: Tuple[float, float, float] = (1.0, 8.0, -1.0)   # radar frame, or None
    clutter_rcs_db: float = 0.0
    log_pad_s: float = 2.0
    gps_drops: Sequence[Tuple[float, float]] = ()   # sensor-time intervals at GPSLevel 3
    gps_gaps: Sequence[Tuple[float, float]] = ()    # sensor-time intervals without rows
    empty_sweeps: Sequence[int] = ()                # radar sweep indices with 0 points
    units: str = 'imperial'
    drop_level: int = 3
    # 'geodesic': true-north NED / headings as real DJI logs and the simulator write them;
    # 'literal': v_east = vx, v_north = vy, heading = 90 - yaw deg (no grid convergence)
    log_convention: str = 'geodesic'


@dataclass
class Truth:
    spec: FactorySpec
    root: Path
    camera_ns: np.ndarray
    radar_ns: np.ndarray
    log_t_sensor: np.ndarray          # (M,) sensor-clock seconds of the written log rows
    calib: Calibration = None

    def rel(self, t_ns) -> np.ndarray:
        return (np.asarray(t_ns, np.int64) - self.spec.t0_s * NS) / NS

    def pose(self, t_ns):
        """Body centre (N, 3), velocity (3,), yaw (N,) at sensor stamps ``t_ns``."""
        return pose_at(self.spec, self.rel(t_ns))

    def camera_path(self, stamp):
        return self.root / 'camera' / f'{int(stamp)}.jpg'

    def radar_path(self, stamp):
        return self.root / 'radar' / f'{int(stamp)}.bin'


def pose_at(spec: FactorySpec, t_rel):
    t = np.atleast_1d(np.asarray(t_rel, np.float64))
    pos = np.asarray(spec.p0) + t[:, None] * np.asarray(spec.v)
    yaw = (spec.yaw0 + spec.yaw_rate * t + np.pi) % (2 * np.pi) - np.pi
    return pos, np.asarray(spec.v, np.float64), yaw


def cam2platform(pitch_deg: float, offset) -> np.ndarray:
    """Camera facing north (+y), pitched up by ``pitch_deg``: OpenCV axes x right, y down,
    z forward as columns in the platform frame."""
    th = math.radians(pitch_deg)
    m = np.eye(4)
    m[:3, 0] = (1.0, 0.0, 0.0)
    m[:3, 1] = (0.0, math.sin(th), -math.cos(th))
    m[:3, 2] = (0.0, math.cos(th), math.sin(th))
    m[:3, 3] = offset
    return m


def make_calib(spec: FactorySpec) -> Calibration:
    cam = CameraCalib(spec.width, spec.height, spec.fx, spec.fy, (spec.width - 1) / 2,
                      (spec.height - 1) / 2, 'rational_polynomial', [0.0] * 8)
    r2p = np.eye(4)
    r2p[:3, 3] = spec.radar_offset
    return Calibration(cam, cam2platform(spec.pitch_deg, spec.cam_offset), r2p, *spec.origin)


def _jpeg_bytes(width, height, seed=0) -> bytes:
    from PIL import Image
    rng = np.random.default_rng(seed)
    img = rng.integers(0, 255, (height, width), dtype=np.uint8)
    buf = io.BytesIO()
    Image.fromarray(img, mode='L').save(buf, format='JPEG', quality=80)
    return buf.getvalue()


def _ned_and_heading(frame, pos, v, yaw):
    """Geodesic NED velocity (N, 3) and compass heading (N,) deg for grid truth."""
    from pyproj import Geod
    geod = Geod(ellps='WGS84')
    a = frame.to_wgs84(pos)
    b = frame.to_wgs84(pos + np.asarray(v)[None] * 1.0)           # 1 s later
    az, _, dist = geod.inv(a[:, 1], a[:, 0], b[:, 1], b[:, 0])
    az, dist = np.radians(np.asarray(az)), np.asarray(dist)
    nose = np.stack([np.cos(yaw), np.sin(yaw), np.zeros_like(yaw)], 1)
    c = frame.to_wgs84(pos + nose)
    hz, _, _ = geod.inv(a[:, 1], a[:, 0], c[:, 1], c[:, 0])
    vel = np.stack([dist * np.cos(az), dist * np.sin(az), np.full(len(pos), -v[2])], 1)
    return vel, np.asarray(hz) % 360.0


def make_recording(root, spec: FactorySpec = None, **kw) -> Truth:
    """Write one recording under ``root/spec.name``; keyword arguments override the spec."""
    from srcf_uav_converters.geo import PlatformFrame
    spec = spec or FactorySpec()
    for k, v in kw.items():
        setattr(spec, k, v)
    root = Path(root) / spec.name
    drone = get_drone(spec.drone_model)
    log_hz = spec.log_hz or drone.log_hz
    meta = RecordingMeta(spec.scene, spec.lighting, spec.drone_model, spec.pitch_deg,
                         spec.camera_fps, spec.radar_hz, log_hz, spec.clock_offset_s,
                         software={'factory': 'tests'}, extra={})
    calib = make_calib(spec)
    w = RecordingWriter(root, meta, calib)
    t0 = spec.t0_s * NS
    n_cam = int(round(spec.duration_s * spec.camera_fps))
    cam_ns = t0 + np.round(np.arange(n_cam) * NS / spec.camera_fps).astype(np.int64)
    jpg = _jpeg_bytes(spec.width, spec.height)
    for s in cam_ns:
        w.write_jpeg_bytes(int(s), jpg)
    n_rad = int(round(spec.duration_s * spec.radar_hz))
    rad_ns = t0 + np.round(np.arange(n_rad) * NS / spec.radar_hz).astype(np.int64)
    p2r = np.linalg.inv(calib.radar2platform)
    for i, s in enumerate(rad_ns):
        rows = []
        if i not in set(spec.empty_sweeps):
            pos, v, _ = pose_at(spec, (s - t0) / NS)
            rows.append(_radar_row(transform_points(p2r, pos)[0], p2r[:3, :3] @ v,
                                   spec.drone_rcs_db, spec.radar_constant_db))
            if spec.clutter is not None:
                rows.append(_radar_row(np.asarray(spec.clutter, float), np.zeros(3),
                                       spec.clutter_rcs_db, spec.radar_constant_db))
        w.write_radar(int(s), np.asarray(rows, np.float32).reshape(-1, 6))
    # flight log on the drone clock, starting on a whole UTC second
    true_off = spec.true_offset_s
    if true_off is None:
        true_off = spec.clock_offset_s or 0.0
    log_start = math.floor(spec.t0_s + true_off - spec.log_pad_s)
    n_log = int(math.ceil((spec.duration_s + 2 * spec.log_pad_s + 1) * log_hz))
    t_log = log_start + np.arange(n_log) / log_hz
    t_sensor = t_log - true_off
    keep = np.ones(n_log, bool)
    for a, b in spec.gps_gaps:
        keep &= ~((t_sensor - spec.t0_s >= a) & (t_sensor - spec.t0_s <= b))
    keep[0] = True            # the log must start on the whole second
    t_log, t_sensor = t_log[keep], t_sensor[keep]
    pos, v, yaw = pose_at(spec, t_sensor - spec.t0_s)
    frame = PlatformFrame(*spec.origin)
    wgs = frame.to_wgs84(pos)
    if spec.log_convention == 'geodesic':
        vel, heading = _ned_and_heading(frame, pos, v, yaw)
    else:
        vel = np.tile([v[1], v[0], -v[2]], (len(pos), 1))
        heading = np.mod(90.0 - np.degrees(yaw), 360.0)
    gps = np.full(len(t_log), 5, int)
    for a, b in spec.gps_drops:
        gps[(t_sensor - spec.t0_s >= a) & (t_sensor - spec.t0_s <= b)] = spec.drop_level
    z = np.zeros(len(t_log))
    log = FlightLog(t=t_log, lat=wgs[:, 0], lon=wgs[:, 1], alt=wgs[:, 2], vel_ned=vel,
                    heading_deg=heading, pitch_deg=z, roll_deg=z, gps_level=gps)
    write_airdata_csv(w.flight_log_path, log, units=spec.units)
    return Truth(spec, root, cam_ns, rad_ns, t_sensor, calib)


def _radar_row(p, v, rcs_db, c_db):
    """(6,) radar row for a point ``p`` (3,) in the radar frame moving at ``v`` (3,)."""
    r = float(np.linalg.norm(p))
    snr = rcs_db + c_db - 40.0 * math.log10(r)
    v_r = float(np.dot(v, p) / r)
    return [p[0], p[1], p[2], v_r, snr, 10.0]


def key_stamps(truth: Truth, key_hz: float = 5.0) -> np.ndarray:
    """The camera stamps on the key grid (the factory's frames start on a grid point)."""
    step = int(round(truth.spec.camera_fps / key_hz))
    return truth.camera_ns[::step]


def set_csv_cell(path, line: int, column: str, value: str, sep: str = ','):
    """Overwrite one cell of a CSV file: 0-based ``line`` (0 = the header), ``column`` by
    its header name."""
    path = Path(path)
    lines = path.read_text().splitlines()
    j = lines[0].split(sep).index(column)
    row = lines[line].split(sep)
    row[j] = value
    lines[line] = sep.join(row)
    path.write_text('\n'.join(lines) + '\n')
