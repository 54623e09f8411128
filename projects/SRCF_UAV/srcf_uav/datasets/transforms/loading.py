"""Loading transforms: multi-frame camera images (undistorted) and stacked radar points.

Errors name the file, the sample (``token``) and the info field, through
``srcf_uav.recording.RecordingError``.
"""
import threading
from typing import Dict, List, Optional, Sequence, Tuple, Union

import cv2
import mmcv
import numpy as np
from mmcv.transforms import BaseTransform
from mmdet3d.registry import TRANSFORMS
from mmdet3d.structures.points import get_points_type
from mmengine.fileio import get

from srcf_uav.recording import RecordingError

#: channels of the stacked per-sample radar file, in order (docs/data_format.md)
RADAR_POINT_FIELDS = ('x', 'y', 'z', 'rcs', 'v_r', 'dt')
_CV2_FLAGS = {'color': cv2.IMREAD_COLOR, 'unchanged': cv2.IMREAD_UNCHANGED,
              'grayscale': cv2.IMREAD_GRAYSCALE}
_INTERP = {'nearest': cv2.INTER_NEAREST, 'bilinear': cv2.INTER_LINEAR,
           'bicubic': cv2.INTER_CUBIC}


def _pad44(m) -> np.ndarray:
    """(3, 3) or (4, 4) -> (4, 4) float64."""
    m = np.asarray(m, np.float64)
    out = np.eye(4)
    out[:m.shape[0], :m.shape[1]] = m
    return out


class UndistortMapCache:
    """cv2 undistortion maps keyed by calibration, built once per process.

    The new camera matrix is the same ``K``: the result is the pinhole image in which
    the info files' ``cam2img`` and 2D annotations live.
    """

    def __init__(self, interpolation: str = 'bilinear'):
        self.interpolation = _INTERP[interpolation]
        self._maps: Dict[tuple, Tuple[np.ndarray, np.ndarray]] = {}   # (key, type) -> maps
        self._lock = threading.Lock()

    @staticmethod
    def key(K, dist, size) -> tuple:
        return (tuple(np.round(np.asarray(K, np.float64).ravel(), 9)),
                tuple(np.round(np.asarray(dist, np.float64).ravel(), 12)), tuple(size))

    def _build(self, K, dist, size: Tuple[int, int], m1type: int):
        k = (self.key(K, dist, size), m1type)
        hit = self._maps.get(k)
        if hit is None:
            with self._lock:
                K = np.asarray(K, np.float64)
                hit = self._maps[k] = cv2.initUndistortRectifyMap(
                    K, np.asarray(dist, np.float64), None, K, tuple(size), m1type)
        return hit

    def maps(self, K, dist, size: Tuple[int, int]):
        """Fixed-point maps (CV_16SC2 + CV_16UC1) for ``size`` = (width, height)."""
        return self._build(K, dist, size, cv2.CV_16SC2)

    def float_map(self, K, dist, size: Tuple[int, int]) -> np.ndarray:
        """(H, W, 2) float32 map: pinhole pixel -> distorted source pixel."""
        return self._build(K, dist, size, cv2.CV_32FC2)[0]

    def __len__(self):
        return len(self._maps)

    def undistort(self, img: np.ndarray, K, dist) -> np.ndarray:
        """(H, W, C) distorted -> (H, W, C) pinhole image (same ``K``)."""
        h, w = img.shape[:2]
        m1, m2 = self.maps(K, dist, (w, h))
        return cv2.remap(img, m1, m2, self.interpolation, borderMode=cv2.BORDER_CONSTANT)


@TRANSFORMS.register_module()
class LoadUAVMultiFrameImages(BaseTransform):
    """Load the key frame and ``num_frames - 1`` history frames of every camera.

    Required keys: ``images`` ({cam: {img_path, cam2img (3, 3), lidar2cam (4, 4),
    timestamp, distortion, ...}}), ``img_sweeps`` (list, newest first), ``token``.

    Added keys (T = num_frames, frames ordered key first then history, cameras in the
    info's order within a frame; V = T * N_cam):
        img (list[np.ndarray]): V arrays (H, W, 3), uint8 (float32 if ``to_float32``),
            BGR as mmcv loads them.
        cam2img (np.ndarray): (V, 4, 4); lidar2cam (V, 4, 4); lidar2img (V, 4, 4).
        ori_cam2img, ori_lidar2img (np.ndarray): (V, 4, 4) copies before augmentation.
        img_timestamp (np.ndarray): (V,) float64 seconds (sensor clock).
        img_undistort_params (list): only with ``undistort='deferred'``, see above.
        filename (list[str]); img_shape, ori_shape, pad_shape ((H, W));
        num_views (int): V; num_frames (int): T; num_cams (int): N_cam.

    Args:
        num_frames (int): key + history frames per camera.
        undistort (bool | str): True -> remap to the pinhole image here (maps cached per
            calibration); 'deferred' -> keep the distorted pixels and record
            ``img_undistort_params`` ((K (3, 3), dist) per view, None if no distortion) so
            that ``UAVImageAug3D`` undistorts in the same remap as its resize/crop/flip
            (one remap at the output size: about 10x cheaper than a full-size remap);
            False -> no undistortion.
        to_float32 (bool): convert to float32.
        color_type (str): 'color' | 'unchanged' | 'grayscale'.
        pad_missing (str | None): None -> too few history frames is an error naming the
            sample and field ``img_sweeps``; 'repeat' -> repeat the oldest available frame.
        interpolation (str): remap interpolation.
        backend_args (dict | None): mmengine file backend; None reads with cv2 directly.
    """

    def __init__(self,
                 num_frames: int = 4,
                 undistort: bool = True,
                 to_float32: bool = False,
                 color_type: str = 'color',
                 pad_missing: Optional[str] = None,
                 interpolation: str = 'bilinear',
                 backend_args: Optional[dict] = None) -> None:
        assert num_frames >= 1, num_frames
        assert pad_missing in (None, 'repeat'), pad_missing
        assert color_type in _CV2_FLAGS, color_type
        assert undistort in (True, False, 'deferred'), undistort
        self.num_frames = num_frames
        self.undistort = undistort
        self.to_float32 = to_float32
        self.color_type = color_type
        self.pad_missing = pad_missing
        self.backend_args = backend_args
        self.interpolation = interpolation
        self.map_cache = UndistortMapCache(interpolation)

    def _frames(self, results: dict) -> List[Tuple[str, dict]]:
        """(field name, {cam: item}) for the key frame and the history frames used."""
        token = results.get('token', results.get('sample_idx'))
        sweeps = list(results.get('img_sweeps', []))
        need = self.num_frames - 1
        if len(sweeps) < need:
            if self.pad_missing != 'repeat':
                raise RecordingError(
                    results.get('img_path', '<info>'), 'img_sweeps',
                    f'{len(sweeps)} history frames, {need} required by num_frames='
                    f'{self.num_frames} (set pad_missing="repeat" to repeat the oldest)',
                    sample=token)
            last = (f'img_sweeps[{len(sweeps) - 1}]', sweeps[-1]) if sweeps else \
                ('images', results['images'])
        frames = [('images', results['images'])]
        for i in range(need):
            frames.append((f'img_sweeps[{i}]', sweeps[i]) if i < len(sweeps) else last)
        return frames

    def _read(self, path: str, field: str, token) -> np.ndarray:
        try:
            data = get(path, backend_args=self.backend_args)
        except FileNotFoundError:
            raise RecordingError(path, field, 'image missing', sample=token) from None
        # libjpeg decodes a truncated file into a partly grey image with only a warning
        if data[:2] == b'\xff\xd8' and data[-2:] != b'\xff\xd9':
            raise RecordingError(path, field, 'corrupt JPEG (truncated: no end marker)',
                                 sample=token)
        img = mmcv.imfrombytes(data, flag=self.color_type)
        if img is None:
            raise RecordingError(path, field, 'image not decodable', sample=token)
        if img.ndim == 2:
            img = img[..., None]
        return img

    @staticmethod
    def _field(item: dict, key: str, where: str, token, path):
        if key not in item:
            raise RecordingError(path, f'{where}.{key}', 'missing in the info file',
                                 sample=token)
        return item[key]

    def transform(self, results: dict) -> dict:
        token = results.get('token', results.get('sample_idx'))
        imgs, filenames, cam2img, lidar2cam, stamps, deferred = [], [], [], [], [], []
        num_cams = None
        for field, cams in self._frames(results):
            if num_cams is None:
                num_cams = len(cams)
            elif len(cams) != num_cams:
                raise RecordingError(results.get('img_path', '<info>'), field,
                                     f'{len(cams)} cameras, key frame has {num_cams}',
                                     sample=token)
            for cam, item in cams.items():
                info = results.get('ann_file', '<info>')
                for key in ('img_path', 'cam2img', 'lidar2cam', 'timestamp'):
                    self._field(item, key, f'{field}.{cam}', token, info)
                img = self._read(item['img_path'], f'{field}.{cam}.img_path', token)
                distorted = any(item.get('distortion') or [])
                if self.undistort == 'deferred':
                    deferred.append((np.asarray(item['cam2img'], np.float64),
                                     np.asarray(item['distortion'], np.float64))
                                    if distorted else None)
                elif self.undistort and distorted:
                    img = self.map_cache.undistort(img, item['cam2img'], item['distortion'])
                    if img.ndim == 2:
                        img = img[..., None]
                if self.to_float32:
                    img = img.astype(np.float32)
                imgs.append(img)
                filenames.append(item['img_path'])
                cam2img.append(_pad44(item['cam2img']))
                lidar2cam.append(np.asarray(item['lidar2cam'], np.float64))
                stamps.append(float(item['timestamp']))
        cam2img = np.stack(cam2img)
        lidar2cam = np.stack(lidar2cam)
        lidar2img = cam2img @ lidar2cam
        results.update(
            img=imgs, filename=filenames, cam2img=cam2img, lidar2cam=lidar2cam,
            lidar2img=lidar2img, ori_cam2img=cam2img.copy(), ori_lidar2img=lidar2img.copy(),
            img_timestamp=np.asarray(stamps, np.float64), img_shape=imgs[0].shape[:2],
            ori_shape=imgs[0].shape[:2], pad_shape=imgs[0].shape[:2],
            num_views=len(imgs), num_frames=self.num_frames, num_cams=num_cams)
        if self.undistort == 'deferred':
            results['img_undistort_params'] = deferred
        return results

    def __repr__(self) -> str:
        return (f'{self.__class__.__name__}(num_frames={self.num_frames}, '
                f'undistort={self.undistort}, to_float32={self.to_float32}, '
                f"color_type='{self.color_type}', pad_missing={self.pad_missing!r})")


@TRANSFORMS.register_module()
class LoadUAVRadarPoints(BaseTransform):
    """Load the stacked per-sample radar file ``radar.points_path``.

    The file is little-endian float32 (N, ``load_dim``) with channels
    ``x, y, z, rcs, v_r, dt`` (platform frame); N = 0 is valid.

    Added keys:
        points (LiDARPoints): (N, len(use_dim)) with ``attribute_dims`` naming the
            non-xyz channels kept (rcs, v_r[, dt]); the platform frame is mmdet3d's LiDAR
            frame.
        radar_origin (np.ndarray): (3,) float32, the radar position (translation of
            ``radar2lidar``), origin of ``v_r``.
        radar_fields (tuple[str]): names of the channels kept.

    Args:
        use_dim (int | Sequence[int]): 5 -> x, y, z, rcs, v_r (the paper's vector);
            6 -> plus the sweep time offset dt; or explicit channel indices.
        load_dim (int): channels in the file.
        coord_type (str): mmdet3d points type ('LIDAR').
        backend_args (dict | None): mmengine file backend.
    """

    def __init__(self,
                 use_dim: Union[int, Sequence[int]] = 5,
                 load_dim: int = len(RADAR_POINT_FIELDS),
                 coord_type: str = 'LIDAR',
                 backend_args: Optional[dict] = None) -> None:
        self.use_dim = list(range(use_dim)) if isinstance(use_dim, int) else list(use_dim)
        self.load_dim = load_dim
        assert max(self.use_dim) < load_dim, (self.use_dim, load_dim)
        assert self.use_dim[:3] == [0, 1, 2], 'the first three channels must be x, y, z'
        self.coord_type = coord_type
        self.backend_args = backend_args

    def transform(self, results: dict) -> dict:
        token = results.get('token', results.get('sample_idx'))
        radar = results['radar']
        path = radar['points_path']
        field = 'radar.points_path'
        feats = radar.get('num_pts_feats', self.load_dim)
        if feats != self.load_dim:   # a reshape to load_dim would silently mix channels
            raise RecordingError(path, 'radar.num_pts_feats', f'{feats} channels in the info, '
                                 f'load_dim={self.load_dim}', sample=token)
        try:
            raw = get(path, backend_args=self.backend_args)
        except FileNotFoundError:
            raise RecordingError(path, field, 'radar points file missing',
                                 sample=token) from None
        row = self.load_dim * 4
        if len(raw) % row:
            raise RecordingError(path, field, f'truncated: {len(raw)} bytes is not a '
                                 f'multiple of {row} (float32 x {self.load_dim})',
                                 sample=token)
        pts = np.frombuffer(raw, dtype='<f4').reshape(-1, self.load_dim)
        bad = ~np.isfinite(pts)
        if bad.any():
            r, c = np.argwhere(bad)[0]
            name = RADAR_POINT_FIELDS[c] if c < len(RADAR_POINT_FIELDS) else str(c)
            raise RecordingError(path, field, f'non-finite {name} in row {r} '
                                 f'({int(bad.any(1).sum())} rows affected)', sample=token)
        pts = np.ascontiguousarray(pts[:, self.use_dim], dtype=np.float32)
        fields = tuple(RADAR_POINT_FIELDS[i] if i < len(RADAR_POINT_FIELDS) else f'c{i}'
                       for i in self.use_dim)
        attribute_dims = {name: i for i, name in enumerate(fields) if i >= 3}
        points_class = get_points_type(self.coord_type)
        results['points'] = points_class(pts, points_dim=pts.shape[-1],
                                         attribute_dims=attribute_dims or None)
        radar2lidar = np.asarray(radar.get('radar2lidar', np.eye(4)), np.float64)
        results['radar_origin'] = radar2lidar[:3, 3].astype(np.float32)
        results['radar_fields'] = fields
        return results

    def __repr__(self) -> str:
        return (f'{self.__class__.__name__}(use_dim={self.use_dim}, load_dim={self.load_dim},'
                f" coord_type='{self.coord_type}')")
