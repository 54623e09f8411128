"""``RaCFormerHead``: the RaCFormer baseline on SRCF-UAV's head.

forward: polar queries (``PolarQueryInit``) -> the radar-aware LSS camera BEV
(``LSSViewTransform`` on the key image, radar points painted in) and the radar pillar BEV
(``RadarPillarBEVEncoder``, the detector's radar encoder, ``radar.bev``) ->
``RaCFormerDecoder`` -> per-layer ``cls_scores`` / ``bbox_preds`` in the query space.

loss: ``SRCFUAVHead``'s (Hungarian matching, focal + L1 on every layer) plus the depth
loss: there is no LiDAR, so the LSS depth distribution is supervised where the GT drones
are: at the feature cell of each GT box centre's projection into the key image (in front
of the camera, inside the image, depth inside ``depth_range``), a classification of the
centre's camera-depth bin (``loss_depth``, mmdet's softmax ``CrossEntropyLoss``; weight from
the config), averaged over those cells. predict: ``SRCFUAVHead``'s.

Query denoising (RaCFormer / SparseBEV, ``denoising=dict(num_groups, centre_noise,
size_noise)``, training only): ``SRCFUAVHead``'s (``QueryDenoising``).
"""
from typing import Dict, List, Optional

import torch
from mmdet3d.registry import MODELS
from mmengine.structures import InstanceData
from torch import Tensor

from .ray_utils import key_lidar2img, project_points
from .srcf_uav_head import SRCFUAVHead

__all__ = ['RaCFormerHead']


@MODELS.register_module()
class RaCFormerHead(SRCFUAVHead):
    """Args (besides ``SRCFUAVHead``'s; ``query_init`` a ``PolarQueryInit``, ``decoder``
    a ``RaCFormerDecoder``):
        view_transform (dict): ``LSSViewTransform`` config.
        loss_depth (dict or None): the depth loss (None = off).
        use_radar_bev (bool): sample the radar pillar BEV in the decoder (False: the
            decoder's radar branch gets zeros, as without radar, while the radar points
            still paint the LSS depth net; the ablation of that branch alone).
    """

    def __init__(self,
                 view_transform: dict,
                 loss_depth: Optional[dict] = dict(type='mmdet.CrossEntropyLoss',
                                                   use_sigmoid=False, loss_weight=2.0),
                 use_radar_bev: bool = True,
                 **kwargs) -> None:
        super().__init__(**kwargs)
        self.view_transform = MODELS.build(view_transform)
        self.loss_depth = MODELS.build(loss_depth) if loss_depth is not None else None
        self.use_radar_bev = use_radar_bev

    # ------------------------------------------------------------------ forward
    def forward(self, mlvl_feats: List[Tensor], radar, metas: List[dict],
                dn: Optional[dict] = None) -> dict:
        """As ``SRCFUAVHead.forward``; ``radar`` a ``RadarBEVFeatures`` (or None); ``dn``
        the ``QueryDenoising`` output (training).

        Returns:
            dict: ``cls_scores`` / ``bbox_preds`` per layer (matching queries), ``init``
            (with ``polar``), ``depth_logits (B, D, h, w)``, ``depth_stride`` (s_y, s_x),
            ``bevs``, and with ``dn`` ``dn_cls_scores`` / ``dn_bbox_preds`` per layer.
        """
        key_feats = [f[:, 0] for f in mlvl_feats]
        init = self.query_init(key_feats, radar, metas)
        geometry = self.geometry(metas, init['query_bbox'].device)
        geometry['polar'] = init['polar']
        lss = self.view_transform(key_feats, geometry['lidar2img'][:, 0],
                                  geometry['pad_shape'], radar)
        radar_bev = getattr(radar, 'bev', None) if self.use_radar_bev else None
        bevs = dict(lss=lss['bev'], radar=radar_bev)
        query_bbox, query_feat, attn_mask, num_dn = self.with_dn(
            dn, init['query_bbox'], init['query_feat'])
        cls_scores, bbox_preds = self.decoder(
            query_bbox=query_bbox, query_feat=query_feat, mlvl_feats=mlvl_feats,
            metas=metas, bevs=bevs, geometry=geometry, attn_mask=attn_mask)
        out = dict(init=init, depth_logits=lss['depth_logits'], depth_stride=lss['stride'],
                   bevs=bevs)
        return self.split_dn(out, cls_scores, bbox_preds, dn, num_dn)

    # ------------------------------------------------------------------ depth loss
    def depth_targets(self, out: dict, metas: List[dict],
                      batch_gt_instances_3d: List[InstanceData]):
        """GT cells and bins: ``(b, row, col, bin)`` long tensors of the GT centres that
        project into the depth map with a depth inside ``depth_range``."""
        logits = out['depth_logits']
        B, _, h, w = logits.shape
        sy, sx = out['depth_stride']
        vt = self.view_transform
        l2i = torch.stack([key_lidar2img(m, logits.device, torch.float32) for m in metas])
        idx = [[] for _ in range(4)]
        for b, gt in enumerate(batch_gt_instances_3d):
            boxes = gt.bboxes_3d
            if len(boxes) == 0:
                continue
            centre = self._gt_centres(gt, logits.device)
            uv, depth = project_points(centre[None], l2i[b:b + 1])
            uv, depth = uv[0], depth[0]
            col = torch.floor(uv[:, 0] / sx).long()
            row = torch.floor(uv[:, 1] / sy).long()
            dbin = vt.depth_bin(depth)
            ok = (dbin >= 0) & (col >= 0) & (col < w) & (row >= 0) & (row < h)
            for lst, v in zip(idx, (torch.full_like(col, b), row, col, dbin)):
                lst.append(v[ok])
        if not idx[0]:
            return None
        return [torch.cat(v) for v in idx]

    def loss_by_feat(self, out: dict, metas: List[dict],
                     batch_gt_instances_3d: List[InstanceData],
                     batch_gt_instances: Optional[List[InstanceData]] = None
                     ) -> Dict[str, Tensor]:
        losses = super().loss_by_feat(out, metas, batch_gt_instances_3d, batch_gt_instances)
        if self.loss_depth is None or out.get('depth_logits') is None:
            self._check_finite(losses, metas)
            return losses
        with torch.autocast(out['depth_logits'].device.type, enabled=False):
            logits = out['depth_logits'].float()
            tgt = self.depth_targets(out, metas, batch_gt_instances_3d)
            if tgt is None or tgt[0].numel() == 0:
                loss = logits.sum() * 0.0                # keeps the graph, no target
            else:
                b, r, c, d = tgt
                cells = logits.permute(0, 2, 3, 1)[b, r, c]              # (M, D)
                loss = self.loss_depth(cells, d, avg_factor=max(float(d.numel()), 1.0))
        losses['loss_depth'] = loss
        self._check_finite(losses, metas)
        return losses
