"""``UAVStreamInferencer``: SRCF-UAV on a live camera stream, each camera frame encoded once.

``SRCFUAV`` takes V = T frames (the key frame + T - 1 history frames, one camera) and runs
ResNet + FPN on all of them for every sample, so on a live stream each camera frame would
be encoded T times. This class takes the frames as they arrive, preprocesses each one as
the config's test pipeline does (the loader's undistortion, ``UAVImageAug3D`` in test
mode on a one-frame results dict, the model's ``data_preprocessor``), encodes it once
(``SRCFUAV._encode_images``) and keeps the FPN levels, the augmented ``lidar2img`` and the
stamp of the last ``(T - 1) * history_stride`` frames, keyed by stamp. On a key frame it
stacks the key frame's levels and the history's into ``(1, V, C, H_l, W_l)``, builds the
metas with ``SRCFUAV._build_metas`` and runs ``pts_bbox_head.predict``: the same numbers as
``SRCFUAV.predict`` on the 4 frames (tests/test_apis/test_uav_stream_inferencer.py).

Shapes: T frames per sample (``num_frames``), V = T views (one camera), C FPN channels,
H_l x W_l the size of FPN level l, H x W the network input, N radar points, D channels.

History: the frames ``s, 2 s, ..., (T - 1) s`` pushed frames before the key frame (s =
``history_stride``), as the converter's ``select_history`` picks camera frames: push every
camera frame (a frame that is no key frame is encoded and cached, nothing more).
Reset (cache emptied): a new recording id, or more than ``max_gap_s`` between two
consecutive pushed frames (the converter drops such samples as ``missing_history``).
Too little history (after a reset): ``pad_missing='repeat'`` repeats the oldest available
history frame, with its own stamp and ``lidar2img`` (the key frame itself when there is
none), as ``LoadUAVMultiFrameImages(pad_missing='repeat')`` does; ``None`` gives no
detections (``push`` returns None) until the history is full.
Undistortion: as the config's loader: ``'deferred'`` hands ``(K, dist)`` to
``UAVImageAug3D`` (one fused remap at the output size), ``True`` remaps the full image
first (``UndistortMapCache``), ``False`` uses the pixels as they are.

Not a registered module: it is built from a config and a model (``from_config``), not by a
config, and mmengine's ``BaseInferencer`` (independent inputs -> visualise / dump) does not
fit a stateful stream.
"""
import copy
import math
from collections import OrderedDict
from typing import Hashable, List, Optional, Sequence, Tuple, Union

import numpy as np
import torch
from mmdet3d.registry import TRANSFORMS
from mmdet3d.structures import Det3DDataSample, LiDARInstance3DBoxes
from torch import Tensor

from srcf_uav.datasets.transforms import UAVImageAug3D, UndistortMapCache

ArrayLike = Union[np.ndarray, Tensor, Sequence]


class StreamInputError(ValueError):
    """Bad input to ``UAVStreamInferencer.push``; ``field`` names the argument."""

    def __init__(self, field: str, message: str):
        self.field = field
        super().__init__(f'{field}: {message}')


class _Frame:
    """One encoded camera frame: ``stamp`` (s), ``lidar2img`` (4, 4) float64 after the
    augmentation, ``feats`` [(1, C, H_l, W_l)] FPN levels."""
    __slots__ = ('stamp', 'lidar2img', 'feats')

    def __init__(self, stamp: float, lidar2img: np.ndarray, feats: List[Tensor]):
        self.stamp, self.lidar2img, self.feats = stamp, lidar2img, feats


def _find(pipeline: Sequence[dict], type_name: str) -> Optional[dict]:
    return next((dict(t) for t in pipeline if t.get('type') == type_name), None)


def _as_numpy(x, field: str, dtype=np.float64) -> np.ndarray:
    if isinstance(x, Tensor):
        x = x.detach().cpu().numpy()
    try:
        return np.asarray(x, dtype)
    except (TypeError, ValueError) as e:
        raise StreamInputError(field, f'not a numeric array ({e})') from None


class UAVStreamInferencer:
    """Streaming SRCF-UAV inference with cached per-frame FPN features.

    Args:
        model (SRCFUAV): the detector (put in eval mode here); one camera.
        img_aug (dict | UAVImageAug3D): the test pipeline's ``UAVImageAug3D`` (its config
            or the transform; test mode is enforced).
        max_gap_s (float): more than this between consecutive frames resets the cache
            (the converter's rule: ``(history_stride + history_gap_tolerance) / fps``).
        num_frames (int): T, key + history frames per sample (the loader's ``num_frames``).
        history_stride (int): pushed frames between consecutive history frames.
        undistort (bool | str): the loader's ``undistort`` (True, 'deferred', False).
        interpolation (str): the loader's remap interpolation (for ``undistort=True``).
        pad_missing (str | None): 'repeat' or None, see the module docstring.
        radar_use_dim (Sequence[int] | int | None): radar channels kept, as
            ``LoadUAVRadarPoints(use_dim)`` (an int n = the first n); None keeps all.
        radar_origin (array (3,), optional): the radar position in the platform frame
            (``radar2lidar``'s translation; zeros when None); ``push`` can override it.
    """

    def __init__(self,
                 model,
                 img_aug: Union[dict, UAVImageAug3D],
                 max_gap_s: float,
                 num_frames: int = 4,
                 history_stride: int = 1,
                 undistort: Union[bool, str] = 'deferred',
                 interpolation: str = 'bilinear',
                 pad_missing: Optional[str] = 'repeat',
                 radar_use_dim: Union[Sequence[int], int, None] = None,
                 radar_origin: Optional[ArrayLike] = None) -> None:
        if num_frames < 1 or history_stride < 1:
            raise ValueError(f'num_frames={num_frames} and history_stride={history_stride} '
                             'must be >= 1')
        if not max_gap_s > 0:
            raise ValueError(f'max_gap_s={max_gap_s} must be > 0')
        if pad_missing not in ('repeat', None):
            raise ValueError(f"pad_missing={pad_missing!r}: 'repeat' or None")
        if undistort not in (True, False, 'deferred'):
            raise ValueError(f"undistort={undistort!r}: True, False or 'deferred'")
        if isinstance(img_aug, dict):
            img_aug = TRANSFORMS.build(dict(img_aug, test_mode=True))
        if not isinstance(img_aug, UAVImageAug3D) or not img_aug.test_mode:
            raise ValueError(f'img_aug must be a test-mode UAVImageAug3D, got {img_aug!r}')
        self.model = model.eval()
        self.img_aug = img_aug
        self.max_gap_s = float(max_gap_s)
        self.num_frames = int(num_frames)
        self.history_stride = int(history_stride)
        self.undistort = undistort
        self.map_cache = UndistortMapCache(interpolation)
        self.pad_missing = pad_missing
        if isinstance(radar_use_dim, int):
            radar_use_dim = list(range(radar_use_dim))
        self.radar_use_dim = None if radar_use_dim is None else list(radar_use_dim)
        self.radar_origin = None if radar_origin is None else \
            _as_numpy(radar_origin, 'radar_origin').reshape(3)
        self.device = next(model.parameters()).device
        self._cache: 'OrderedDict[float, _Frame]' = OrderedDict()
        self._recording: Optional[Hashable] = None
        self._last_stamp: Optional[float] = None

    @classmethod
    def from_config(cls, cfg, model=None, checkpoint: Optional[str] = None,
                    device: str = 'cpu', **kwargs) -> 'UAVStreamInferencer':
        """Settings from ``cfg``'s test pipeline (``LoadUAVMultiFrameImages``:
        num_frames, undistort, interpolation; ``UAVImageAug3D``; ``LoadUAVRadarPoints``:
        use_dim); ``model`` built from ``cfg.model`` (and ``checkpoint`` loaded) when None.
        ``kwargs`` (``max_gap_s`` at least) override / complete the constructor's."""
        from mmengine.config import Config
        if isinstance(cfg, str):
            cfg = Config.fromfile(cfg)
        loader = cfg.get('test_dataloader') or {}
        pipeline = loader.get('dataset', {}).get('pipeline') or cfg.get('test_pipeline')
        if not pipeline:
            raise ValueError('the config has no test pipeline (test_dataloader.dataset.'
                             'pipeline or test_pipeline)')
        aug = _find(pipeline, 'UAVImageAug3D')
        if aug is None:
            raise ValueError('the test pipeline has no UAVImageAug3D')
        load = _find(pipeline, 'LoadUAVMultiFrameImages')
        if load is None:
            raise ValueError('the test pipeline has no LoadUAVMultiFrameImages')
        load = TRANSFORMS.build(load)             # its defaults fill what the config omits
        radar = _find(pipeline, 'LoadUAVRadarPoints')
        settings = dict(img_aug=aug, num_frames=load.num_frames, undistort=load.undistort,
                        interpolation=load.interpolation,
                        radar_use_dim=TRANSFORMS.build(radar).use_dim if radar else None)
        settings.update(kwargs)
        if model is None:
            from mmdet3d.registry import MODELS
            from mmengine.registry import init_default_scope
            init_default_scope(cfg.get('default_scope', 'mmdet3d'))
            model = MODELS.build(copy.deepcopy(cfg.model))
            if checkpoint:
                from mmengine.runner import load_checkpoint
                load_checkpoint(model, checkpoint, map_location='cpu')
            model = model.to(device)
        return cls(model, **settings)

    # ------------------------------------------------------------------ state
    @property
    def cached_stamps(self) -> List[float]:
        """Stamps (s) of the cached frames, oldest first."""
        return list(self._cache)

    @property
    def cache_size(self) -> int:
        """Frames kept: ``(num_frames - 1) * history_stride``."""
        return (self.num_frames - 1) * self.history_stride

    def reset(self) -> None:
        """Empty the cache (also called on a gap or a new recording)."""
        self._cache.clear()
        self._recording = None
        self._last_stamp = None

    # ------------------------------------------------------------------ input checks
    @staticmethod
    def _check_image(image) -> np.ndarray:
        if not isinstance(image, np.ndarray):
            raise StreamInputError('image', f'expected a numpy array (H, W, 3), got '
                                   f'{type(image).__name__}')
        if image.ndim != 3 or image.shape[2] != 3 or min(image.shape[:2]) < 1:
            raise StreamInputError('image', f'expected shape (H, W, 3) BGR, got '
                                   f'{tuple(image.shape)}')
        if image.dtype not in (np.uint8, np.float32):
            raise StreamInputError('image', f'expected uint8 (or float32 0-255), got '
                                   f'{image.dtype}')
        return image

    @staticmethod
    def _check_matrix(m, field: str, shapes: Tuple[Tuple[int, int], ...]) -> np.ndarray:
        if m is None:
            raise StreamInputError(field, 'missing')
        m = _as_numpy(m, field)
        if m.shape not in shapes:
            raise StreamInputError(field, f'expected shape {" or ".join(map(str, shapes))}, '
                                   f'got {m.shape}')
        if not np.isfinite(m).all():
            raise StreamInputError(field, 'non-finite entries')
        return m

    def _check_radar(self, points) -> Optional[Tensor]:
        if points is None:
            return None
        pts = _as_numpy(points, 'radar_points', np.float32)
        if pts.ndim != 2:
            raise StreamInputError('radar_points', f'expected (N, D), got {pts.shape}')
        if self.radar_use_dim is not None:
            if pts.shape[1] <= max(self.radar_use_dim):
                raise StreamInputError('radar_points', f'{pts.shape[1]} channels, use_dim '
                                       f'{self.radar_use_dim} needs {max(self.radar_use_dim) + 1}')
            pts = pts[:, self.radar_use_dim]
        bad = ~np.isfinite(pts)
        if bad.any():
            raise StreamInputError('radar_points', f'non-finite value in row '
                                   f'{int(np.argwhere(bad)[0, 0])}')
        return torch.from_numpy(np.ascontiguousarray(pts)).to(self.device)

    def _undistort_params(self, cam2img, distortion):
        """(K (3, 3), dist) or None (no distortion, or ``undistort=False``)."""
        if distortion is None or self.undistort is False:
            return None
        dist = _as_numpy(distortion, 'distortion').ravel()
        if not np.isfinite(dist).all():
            raise StreamInputError('distortion', 'non-finite entries')
        if not dist.any():
            return None
        K = self._check_matrix(cam2img, 'cam2img', ((3, 3), (4, 4)))[:3, :3]
        return K, dist

    # ------------------------------------------------------------------ per frame
    def preprocess(self, image: np.ndarray, lidar2img: ArrayLike, cam2img=None,
                   distortion=None) -> Tuple[Tensor, np.ndarray]:
        """One raw frame -> ``(img (1, 3, H, W) normalised on the model's device,
        lidar2img (4, 4) float64 after the augmentation)``, as the test pipeline + the
        model's ``data_preprocessor`` do for that frame."""
        image = self._check_image(image)
        l2i = self._check_matrix(lidar2img, 'lidar2img', ((4, 4),))
        ud = self._undistort_params(cam2img, distortion)
        if ud is not None and self.undistort is True:   # the loader's full-size remap
            image = self.map_cache.undistort(image, ud[0], ud[1])
            ud = None
        results = dict(img=[image], lidar2img=l2i[None])
        if ud is not None:
            results['img_undistort_params'] = [ud]
        results = self.img_aug(results)
        img = np.ascontiguousarray(results['img'][0])   # as Pack3DDetInputs: (3, H, W)
        img_t = torch.from_numpy(img).permute(2, 0, 1).contiguous()[None]
        data = self.model.data_preprocessor(
            dict(inputs=dict(img=[img_t]), data_samples=[Det3DDataSample()]), False)
        return data['inputs']['imgs'].flatten(0, 1), np.asarray(results['lidar2img'][0])

    @torch.no_grad()
    def push(self, image: np.ndarray, stamp_s: float, lidar2img: ArrayLike,
             recording: Hashable = None, radar_points: Optional[ArrayLike] = None,
             is_key: bool = False, cam2img: Optional[ArrayLike] = None,
             distortion: Optional[ArrayLike] = None,
             radar_origin: Optional[ArrayLike] = None) -> Optional[Det3DDataSample]:
        """Take one camera frame; on a key frame return the detections.

        Args:
            image (np.ndarray): (H, W, 3) uint8 BGR, as the loader reads it (distorted
                when ``distortion`` is given).
            stamp_s (float): the frame's stamp (s, sensor clock), increasing.
            lidar2img (array (4, 4)): platform -> raw image pixels (``cam2img @
                lidar2cam`` of the info file, before the augmentation).
            recording (hashable): a new value resets the cache.
            radar_points (array (N, D), optional): the key frame's stacked radar points
                (the per-sample file's channels; ``radar_use_dim`` selects); ignored on
                other frames; None = no radar input (as ``predict`` without ``points``).
            is_key (bool): run the head on this frame.
            cam2img (array (3, 3) or (4, 4)) and distortion (sequence): the camera's
                intrinsics and distortion coefficients, needed for undistortion.
            radar_origin (array (3,), optional): overrides the constructor's.

        Returns:
            Det3DDataSample | None: ``pred_instances_3d`` (``bboxes_3d``
            ``LiDARInstance3DBoxes`` box_dim 9, ``scores_3d``, ``labels_3d``) and the
            metainfo used (``lidar2img`` (V, 4, 4), ``img_timestamp`` (V,)) on a key
            frame; None on other frames (and with ``pad_missing=None`` while the history
            is short).
        """
        # every check before any state changes
        try:
            stamp = float(stamp_s)
        except (TypeError, ValueError):
            raise StreamInputError('stamp_s', f'not a number: {stamp_s!r}') from None
        if not math.isfinite(stamp):
            raise StreamInputError('stamp_s', f'not finite: {stamp}')
        same = self._last_stamp is not None and recording == self._recording
        if same and stamp <= self._last_stamp:
            raise StreamInputError('stamp_s', f'{stamp!r} is not after the previous frame\'s '
                                   f'{self._last_stamp!r} (recording {recording!r})')
        pts = self._check_radar(radar_points) if is_key else None
        origin = self.radar_origin if radar_origin is None else \
            self._check_matrix(np.reshape(_as_numpy(radar_origin, 'radar_origin'), (-1,)),
                               'radar_origin', ((3,),))
        img, l2i = self.preprocess(image, lidar2img, cam2img, distortion)

        if not same or stamp - self._last_stamp > self.max_gap_s:
            self._cache.clear()
        self._recording, self._last_stamp = recording, stamp
        if not is_key and self.cache_size == 0:
            return None                     # T = 1: a non-key frame is never used
        frame = _Frame(stamp, l2i, self.model._encode_images(img))
        out = self._predict(frame, img, pts, origin, recording) if is_key else None
        self._cache[stamp] = frame
        while len(self._cache) > self.cache_size:
            self._cache.popitem(last=False)
        return out

    # ------------------------------------------------------------------ key frame
    def history(self) -> List[Optional[float]]:
        """Stamps of the history frames a key frame pushed now would use (newest first;
        None where missing)."""
        frames = list(self._cache.values())
        return [frames[-i * self.history_stride].stamp
                if i * self.history_stride <= len(frames) else None
                for i in range(1, self.num_frames)]

    def _frames(self, key: _Frame) -> Optional[List[_Frame]]:
        """The key frame + T - 1 history frames (filled per ``pad_missing``)."""
        cached = list(self._cache.values())
        hist = [cached[-i * self.history_stride] for i in range(1, self.num_frames)
                if i * self.history_stride <= len(cached)]
        need = self.num_frames - 1
        if len(hist) < need:
            if self.pad_missing is None:
                return None
            hist += [hist[-1] if hist else key] * (need - len(hist))
        return [key] + hist

    def _predict(self, key: _Frame, img: Tensor, points: Optional[Tensor],
                 origin: Optional[np.ndarray], recording) -> Optional[Det3DDataSample]:
        frames = self._frames(key)
        if frames is None:
            return None
        V = len(frames)
        mlvl_feats = [torch.cat([f.feats[lvl] for f in frames])[None]
                      for lvl in range(len(key.feats))]
        hw = tuple(int(v) for v in img.shape[-2:])
        ds = Det3DDataSample(metainfo=dict(
            lidar2img=np.stack([f.lidar2img for f in frames]),
            img_timestamp=np.array([f.stamp for f in frames], np.float64),
            timestamp=key.stamp, recording=recording, img_shape=self.img_aug.final_size,
            pad_shape=hw, batch_input_shape=hw, num_views=V, num_frames=V, num_cams=1,
            box_type_3d=LiDARInstance3DBoxes))
        if origin is not None:
            ds.set_metainfo(dict(radar_origin=origin.astype(np.float32)))
        # _build_metas reads B, V and (H, W) from the image tensor: a view, no copy
        metas = self.model._build_metas([ds], img[None].expand(1, V, *img.shape[1:]))
        radar = self.model.extract_radar_feat(None if points is None else [points])
        results = self.model.pts_bbox_head.predict(mlvl_feats, radar, metas)
        return self.model.add_pred_to_datasample([ds], results)[0]
