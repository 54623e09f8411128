"""``SRCFUAV``: the detector (paper Fig. 1): image encoder (ResNet + FPN, shared over all
frames), radar encoder (optional), and the sparse query head.

Inputs (``docs/model_design.md``): ``inputs['imgs']`` ``(B, V, 3, H, W)`` with V = frames x
cameras, key frame's cameras first; ``inputs['points']`` list of ``(N_b, D)`` radar points.
"""
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np
import torch
from torch import Tensor

from mmdet3d.models.detectors import Base3DDetector
from mmdet3d.registry import MODELS
from mmdet3d.structures import Det3DDataSample

from .frame_feature_cache import FrameFeatureCache
from .ray_utils import shape_hw


def _to_numpy(x) -> np.ndarray:
    if isinstance(x, Tensor):
        return x.detach().cpu().numpy()
    return np.asarray(x)


@MODELS.register_module()
class SRCFUAV(Base3DDetector):
    """Sparse radar-camera fusion detector.

    Args:
        img_backbone (dict): ``mmdet.ResNet`` config.
        img_neck (dict): ``mmdet.FPN`` config.
        pts_bbox_head (dict): ``SRCFUAVHead`` config.
        radar_encoder (dict, optional): ``RadarMLPEncoder`` config; ``None`` = image only
            (the radar points, if any, are ignored).
        stop_prev_grad (bool): history frames (all views but the key frame's cameras) go
            through backbone + neck under ``torch.no_grad`` and with the backbone / neck
            in eval mode, as SparseBEV does: no activations are stored for them (memory
            and time), and in eval mode BatchNorm normalises them with the running
            statistics instead of the statistics of a separate, gradient-free batch (and
            does not update the running statistics with them). The modules are put back
            in their previous mode afterwards (mmdet's ``ResNet.train`` keeps
            ``norm_eval`` / ``frozen_stages``).
        num_cams (int): cameras per frame (V = num_frames x num_cams); overridden by the
            ``num_cams`` metainfo when present.
        backbone_checkpoint (str, optional): a local checkpoint of the image backbone
            (e.g. ImageNet weights): it becomes the
            backbone's ``init_cfg`` (``Pretrained``) at build time, so
            ``--cfg-options model.backbone_checkpoint=PATH`` works for every config.
        scratch_backbone (dict, optional): backbone settings applied when there is no
            checkpoint (e.g. ``frozen_stages=-1, norm_eval=False``: freezing a random stem
            or random BatchNorm statistics would not train).
        frame_cache_size (int): 0 = off; else, outside training, the FPN levels of the
            last this many encoded frames are kept and an input image equal to one of them
            is not encoded again (``FrameFeatureCache``): consecutive test samples of a
            recording share history frames. Cleared by ``train()`` and
            ``load_state_dict``.
        img_channels_last (bool): run the image encoder (backbone + neck) in the
            channels-last memory format: its weights are converted at build time, each
            image batch in ``_encode_images``, and the FPN levels come back contiguous, so
            everything after the encoder sees the layout it always had. The same function
            (fp32 levels, losses and gradients equal to 1e-4, tested); on a CPU it avoids
            ATen's NCHW ``max_pool2d`` (the ResNet stem's: 29 against 2.2 ms channels-last
            at 1 x 64 x 144 x 256, 1 thread) and oneDNN's layout reorders. Off in the
            configs (README: "Channels-last image encoder").
        data_preprocessor (dict): ``Det3DDataPreprocessor`` config (the dataset config's
            ``img_data_preprocessor``).
        train_cfg / test_cfg (dict, optional): mmdet3d-style; ``train_cfg['pts']`` /
            ``test_cfg['pts']`` are handed to the head when it has none.
    """

    def __init__(self,
                 img_backbone: dict,
                 img_neck: dict,
                 pts_bbox_head: dict,
                 radar_encoder: Optional[dict] = None,
                 stop_prev_grad: bool = True,
                 num_cams: int = 1,
                 backbone_checkpoint: Optional[str] = None,
                 scratch_backbone: Optional[dict] = None,
                 frame_cache_size: int = 0,
                 img_channels_last: bool = False,
                 data_preprocessor: Optional[dict] = None,
                 train_cfg: Optional[dict] = None,
                 test_cfg: Optional[dict] = None,
                 init_cfg: Optional[dict] = None) -> None:
        super().__init__(data_preprocessor=data_preprocessor, init_cfg=init_cfg)
        img_backbone = dict(img_backbone)
        if backbone_checkpoint:
            img_backbone['init_cfg'] = dict(type='Pretrained', checkpoint=backbone_checkpoint)
        elif scratch_backbone:
            img_backbone.update(scratch_backbone)
        self.img_backbone = MODELS.build(img_backbone)
        self.img_neck = MODELS.build(img_neck)
        self.radar_encoder = MODELS.build(radar_encoder) if radar_encoder else None
        head = dict(pts_bbox_head)
        if train_cfg is not None and 'train_cfg' not in head:
            head['train_cfg'] = train_cfg.get('pts', train_cfg)
        if test_cfg is not None and 'test_cfg' not in head:
            head['test_cfg'] = test_cfg.get('pts', test_cfg)
        self.pts_bbox_head = MODELS.build(head)
        self.stop_prev_grad = stop_prev_grad
        self.num_cams = num_cams
        self.train_cfg = train_cfg
        self.test_cfg = test_cfg
        self.frame_cache = FrameFeatureCache(frame_cache_size) if frame_cache_size else None
        self.img_channels_last = img_channels_last
        if img_channels_last:
            self.img_backbone.to(memory_format=torch.channels_last)
            self.img_neck.to(memory_format=torch.channels_last)

    def train(self, mode: bool = True):
        """As ``nn.Module.train``; also empties the frame cache (the weights may change)."""
        if self.frame_cache is not None:
            self.frame_cache.clear()
        return super().train(mode)

    def _load_from_state_dict(self, *args, **kwargs):
        """Empties the frame cache when weights are loaded: here rather than in
        ``load_state_dict``, because mmengine's ``load_checkpoint`` calls each module's
        ``_load_from_state_dict`` directly (``torch``'s ``load_state_dict`` does too)."""
        if self.frame_cache is not None:
            self.frame_cache.clear()
        return super()._load_from_state_dict(*args, **kwargs)

    # ------------------------------------------------------------------ features
    def _encode_images(self, imgs: Tensor) -> List[Tensor]:
        """(M, 3, H, W) -> FPN levels [(M, C, H_l, W_l)], contiguous."""
        if self.img_channels_last:
            imgs = imgs.contiguous(memory_format=torch.channels_last)
        # a no-op (the same tensor) for levels already contiguous, i.e. the NCHW encoder's
        return [f.contiguous() for f in self.img_neck(self.img_backbone(imgs))]

    def extract_img_feat(self, imgs: Tensor, num_key_views: int,
                         use_cache: bool = True) -> List[Tensor]:
        """``imgs (B, V, 3, H, W)`` -> per level ``(B, V, C, H_l, W_l)`` (shared weights).

        With ``stop_prev_grad`` in training, views ``num_key_views..`` run without
        gradients and with the image encoder in eval mode (see the class docstring).
        Outside training the frame cache (``frame_cache_size``) serves the images it
        holds, unless ``use_cache=False`` (a traced graph must encode every image).
        """
        B, V = imgs.shape[:2]
        k = min(num_key_views, V)
        if use_cache and self.frame_cache is not None and not self.training:
            return self._encode_cached(imgs)
        if self.stop_prev_grad and self.training and k < V:
            key = self._encode_images(imgs[:, :k].flatten(0, 1))
            was_bb, was_neck = self.img_backbone.training, self.img_neck.training
            self.img_backbone.eval()
            self.img_neck.eval()
            with torch.no_grad():
                prev = self._encode_images(imgs[:, k:].flatten(0, 1))
            # ResNet.train() returns None (cannot chain); it re-applies norm_eval.
            self.img_backbone.train(was_bb)
            self.img_neck.train(was_neck)
            return [torch.cat([kf.unflatten(0, (B, k)), pf.unflatten(0, (B, V - k))], dim=1)
                    for kf, pf in zip(key, prev)]
        feats = self._encode_images(imgs.flatten(0, 1))
        return [f.unflatten(0, (B, V)) for f in feats]

    def _encode_cached(self, imgs: Tensor) -> List[Tensor]:
        """``imgs (B, V, 3, H, W)`` -> per level ``(B, V, C, H_l, W_l)``, encoding only the
        images the frame cache does not hold (in one batch)."""
        B, V = imgs.shape[:2]
        flat = imgs.flatten(0, 1)
        cache = self.frame_cache
        fps = [cache.fingerprint(im) for im in flat]
        per_img = [cache.get(im, fp) for im, fp in zip(flat, fps)]
        missing, alias = [], {}          # alias: a repeat of an image already missing
        for i, f in enumerate(per_img):
            if f is None:
                same = [m for m in missing if fps[m] == fps[i] and torch.equal(flat[m], flat[i])]
                if same:
                    alias[i] = same[0]
                else:
                    missing.append(i)
        if missing:
            new = self._encode_images(flat[missing])
            for j, i in enumerate(missing):
                per_img[i] = [lvl[j] for lvl in new]
                cache.put(flat[i], per_img[i], fps[i])
        for i, m in alias.items():
            per_img[i] = per_img[m]
        return [torch.stack([f[lvl] for f in per_img]).unflatten(0, (B, V))
                for lvl in range(len(per_img[0]))]

    def extract_radar_feat(self, points: Optional[List[Tensor]]):
        if self.radar_encoder is None or points is None:
            return None
        return self.radar_encoder(points)

    # ------------------------------------------------------------------ metas
    def _build_metas(self, batch_data_samples: Sequence[Det3DDataSample], imgs: Tensor
                     ) -> List[dict]:
        """Per-sample metainfo plus the tensors the head's modules use, on the image
        device:

        - ``lidar2img`` (V, 4, 4) float32 (after augmentation),
        - ``time_diff`` (V,) float32 seconds ``t_key - t_v`` (>= 0 for history; the
          absolute stamps are subtracted in float64 first),
        - ``radar_origin`` (3,) float32 (zeros when absent),
        - ``img_shape`` / ``pad_shape`` / ``batch_input_shape`` (H, W) tuples.
        """
        device = imgs.device
        B, V = imgs.shape[:2]
        metas = []
        for ds in batch_data_samples:
            meta = dict(ds.metainfo)
            l2i = _to_numpy(meta['lidar2img']).astype(np.float64).reshape(-1, 4, 4)
            assert l2i.shape[0] == V, f'lidar2img has {l2i.shape[0]} views, images {V}'
            ts = meta.get('img_timestamp')
            if ts is None:
                tdiff = np.zeros(V)
            else:
                ts = _to_numpy(ts).astype(np.float64).reshape(-1)
                tdiff = ts[0] - ts
            origin = meta.get('radar_origin')
            origin = np.zeros(3) if origin is None else _to_numpy(origin).reshape(3)
            meta['lidar2img'] = torch.as_tensor(l2i, dtype=torch.float32, device=device)
            meta['time_diff'] = torch.as_tensor(tdiff.astype(np.float32), device=device)
            meta['radar_origin'] = torch.as_tensor(origin, dtype=torch.float32, device=device)
            hw = tuple(int(v) for v in imgs.shape[-2:])
            for key in ('img_shape', 'pad_shape'):
                meta[key] = hw if meta.get(key) is None else shape_hw(meta[key])
            meta['batch_input_shape'] = hw
            meta.setdefault('num_views', V)
            meta.setdefault('num_cams', self.num_cams)
            metas.append(meta)
        return metas

    def extract_feat(self, batch_inputs_dict: dict,
                     batch_data_samples: Sequence[Det3DDataSample]
                     ) -> Tuple[List[Tensor], object, List[dict]]:
        imgs = batch_inputs_dict['imgs']
        if imgs.dim() == 4:  # single view
            imgs = imgs[:, None]
        metas = self._build_metas(batch_data_samples, imgs)
        num_cams = int(metas[0].get('num_cams', self.num_cams) or self.num_cams)
        mlvl_feats = self.extract_img_feat(imgs, num_cams)
        radar = self.extract_radar_feat(batch_inputs_dict.get('points'))
        return mlvl_feats, radar, metas

    # ------------------------------------------------------------------ modes
    def loss(self, batch_inputs_dict: dict, batch_data_samples: List[Det3DDataSample],
             **kwargs) -> Dict[str, Tensor]:
        mlvl_feats, radar, metas = self.extract_feat(batch_inputs_dict, batch_data_samples)
        gt_3d = [ds.gt_instances_3d for ds in batch_data_samples]
        gt_2d = [ds.gt_instances if 'gt_instances' in ds and 'bboxes' in ds.gt_instances
                 else None for ds in batch_data_samples]
        if any(g is None for g in gt_2d):
            gt_2d = None
        return self.pts_bbox_head.loss(mlvl_feats, radar, metas, gt_3d, gt_2d)

    def predict(self, batch_inputs_dict: dict, batch_data_samples: List[Det3DDataSample],
                **kwargs) -> List[Det3DDataSample]:
        mlvl_feats, radar, metas = self.extract_feat(batch_inputs_dict, batch_data_samples)
        results = self.pts_bbox_head.predict(mlvl_feats, radar, metas)
        return self.add_pred_to_datasample(batch_data_samples, results)

    def _forward(self, batch_inputs_dict: dict,
                 batch_data_samples: Optional[List[Det3DDataSample]] = None, **kwargs):
        """Raw head outputs: ``(cls_scores, bbox_preds)`` per-layer lists."""
        if batch_data_samples is None:
            raise ValueError('SRCFUAV needs the data samples (camera matrices, time stamps)')
        mlvl_feats, radar, metas = self.extract_feat(batch_inputs_dict, batch_data_samples)
        out = self.pts_bbox_head(mlvl_feats, radar, metas)
        return out['cls_scores'], out['bbox_preds']

    def aug_test(self, *args, **kwargs):
        raise NotImplementedError('test-time augmentation is not supported')
