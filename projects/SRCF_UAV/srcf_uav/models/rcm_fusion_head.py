"""RCM-Fusion head (image + radar, ICRA 2024; ``shared/reference/baselines.md`` section 3):
``BEVFormerHead`` with the radar-guided BEV encoder and the instance-level refinement, on
``SRCFUAVHead``'s losses, matching and decoding.

Symbols: ``B`` batch, ``Q_bev = bev_h * bev_w`` BEV cells, ``Q`` object queries, ``K``
refined boxes, ``C`` embed dims, ``C_r`` radar BEV channels.

forward (one frame: RCM has no temporal history)::

    radar_bev = proj(resize(radar.bev to the BEV grid))      # (B, Q_bev, C)
    bev = RCMFusionEncoder(key-frame feats, lidar2img, radar_bev)
    cls_scores, bbox_preds, query = BEVFormerDecoder(bev)     # per layer, query space
    top-K of the last layer by score -> InstanceLevelFusion(boxes, query features (both
    detached, as RCM), radar points, key-view image level) -> refined boxes

loss: ``SRCFUAVHead``'s (every layer) + ``refine.loss_bbox``: L1 (``loss_refine``) of the
refined top-K boxes against the GT the last layer's Hungarian matching gave their queries,
on the refined components (x, y, w, l, h, vx, vy; ``code_weights``), averaged over the
matched top-K boxes (RCM re-matches the refined boxes on their own).
predict: the last layer with its top-K boxes replaced by the refined ones, then
``SRCFUAVHead.predict_by_feat``.
"""
from typing import Dict, List, Optional

import torch
import torch.nn.functional as F
from mmdet3d.registry import MODELS
from mmengine.structures import InstanceData
from torch import Tensor, nn

from .bevformer_head import BEVFormerHead
from .box_coding import QUERY_DIM, lidar_to_query
from .instance_level_fusion import REFINED
from .srcf_uav_decoder import decoder_geometry

__all__ = ['RCMFusionHead']


@MODELS.register_module()
class RCMFusionHead(BEVFormerHead):
    """Args:
        encoder (dict): ``RCMFusionEncoder`` config.
        decoder (dict): ``BEVFormerDecoder`` config.
        refine (dict): ``InstanceLevelFusion`` config.
        num_refine (int): K, top-scored boxes refined (RCM: 300; at most Q).
        refine_img_level (int): the FPN level the refinement samples.
        radar_channels (int, optional): C_r of the radar encoder's BEV (None = C; a
            Linear maps C_r -> C otherwise).
        loss_refine (dict): loss of the refined boxes (RCM: L1, 0.25).
        num_frames (int): 1 (RCM: one image frame).
        **kwargs: ``SRCFUAVHead`` arguments.
    """

    def __init__(self, encoder: dict, decoder: dict, refine: dict, num_refine: int = 300,
                 refine_img_level: int = 0, radar_channels: Optional[int] = None,
                 loss_refine: dict = dict(type='mmdet.L1Loss', loss_weight=0.25),
                 num_frames: int = 1, **kwargs) -> None:
        assert num_frames == 1, 'RCM-Fusion uses one image frame'
        super().__init__(encoder=encoder, decoder=decoder, num_frames=1, **kwargs)
        C = self.encoder.embed_dims
        self.refine = MODELS.build(refine)
        self.num_refine = num_refine
        self.refine_img_level = refine_img_level
        self.radar_proj = nn.Identity() if radar_channels in (None, C) \
            else nn.Linear(radar_channels, C)
        self.loss_refine = MODELS.build(loss_refine)
        mask = torch.zeros(QUERY_DIM)
        mask[list(REFINED)] = 1.0
        self.register_buffer('refine_mask', mask, persistent=False)

    def radar_bev_tokens(self, bev: Tensor) -> Tensor:
        """Radar BEV ``(B, C_r, Y, X)`` over ``pc_range`` -> tokens ``(B, Q_bev, C)`` on the
        encoder's grid (bilinear resize where the grids differ; the same extent)."""
        hw = (self.encoder.bev_h, self.encoder.bev_w)
        if tuple(bev.shape[-2:]) != hw:
            bev = F.interpolate(bev, size=hw, mode='bilinear', align_corners=False)
        return self.radar_proj(bev.flatten(2).transpose(1, 2))

    def forward(self, mlvl_feats: List[Tensor], radar, metas: List[dict]) -> dict:
        """Args:
            mlvl_feats (list[Tensor]): per level ``(B, V, C, H_l, W_l)`` (key view first;
                further frames are ignored).
            radar: ``RadarBEVFeatures`` (``RadarPillarBEVEncoder``: points and ``bev``).
            metas (list[dict]): per sample, ``lidar2img``, input shape, ``radar_origin``.

        Returns:
            dict: ``cls_scores`` / ``bbox_preds`` per layer, ``bev``, ``init``
            (``proposal=None``) and ``refine``: ``index (B, K)`` query indices, ``bbox
            (B, K, 10)``, ``has_points (B, K)``.
        """
        if radar is None or getattr(radar, 'bev', None) is None:
            raise ValueError('RCMFusionHead needs a radar BEV (RadarPillarBEVEncoder)')
        geometry = decoder_geometry(metas, mlvl_feats[0].device)
        lidar2img, input_hw = geometry['lidar2img'], geometry['pad_shape']
        num_cams = int(metas[0].get('num_cams') or 1)
        feats = [f[:, :num_cams] for f in mlvl_feats]
        radar_bev = self.radar_bev_tokens(radar.bev.to(feats[0].dtype))
        bev = self.encoder(feats, lidar2img[:, :num_cams], input_hw, radar_bev)
        cls_scores, bbox_preds, query = self.decoder(
            bev, (self.encoder.bev_h, self.encoder.bev_w), return_query=True)

        k = min(self.num_refine, bbox_preds[-1].shape[1])
        index = cls_scores[-1].detach().float().sigmoid().max(-1).values.topk(k, dim=1)[1]

        def take(x):                                   # (B, Q, D) -> (B, K, D)
            return torch.gather(x, 1, index[..., None].expand(-1, -1, x.shape[-1]))
        refine = self.refine(take(bbox_preds[-1].detach()), take(query.detach()), radar,
                             feats[self.refine_img_level][:, 0], lidar2img[:, 0],
                             input_hw, geometry['radar_origin'])
        refine['index'] = index
        return dict(cls_scores=cls_scores, bbox_preds=bbox_preds, bev=bev,
                    init=dict(proposal=None), refine=refine)

    # ------------------------------------------------------------------ loss
    def loss_by_feat(self, out: dict, metas: List[dict],
                     batch_gt_instances_3d: List[InstanceData],
                     batch_gt_instances: Optional[List[InstanceData]] = None
                     ) -> Dict[str, Tensor]:
        losses = super().loss_by_feat(out, metas, batch_gt_instances_3d, batch_gt_instances)
        with torch.autocast(out['bbox_preds'][-1].device.type, enabled=False):
            losses['refine.loss_bbox'] = self.refine_loss(out, batch_gt_instances_3d)
        self._check_finite(losses, metas)
        return losses

    def refine_loss(self, out: dict, batch_gt_instances_3d: List[InstanceData]) -> Tensor:
        """L1 of the refined boxes against the last layer's matched GT (module docstring)."""
        cls_last = out['cls_scores'][-1].float()
        box_last = out['bbox_preds'][-1].float()
        refine = out['refine']
        index, refined = refine['index'], refine['bbox'].float()
        preds, targets, weights = [], [], []
        for b, gt in enumerate(batch_gt_instances_3d):
            boxes = gt.bboxes_3d
            boxes = boxes.tensor if hasattr(boxes, 'tensor') else boxes
            boxes = boxes.to(device=box_last.device, dtype=torch.float32)
            gt_reg = self._to_reg(lidar_to_query(boxes, self.pc_range)) \
                if boxes.shape[0] else boxes.new_zeros(0, 10)
            labels = gt.labels_3d.to(box_last.device).long()
            # the same (deterministic) Hungarian matching as the last layer's loss
            _, _, bbox_t, bbox_w, _ = self._get_target_single(cls_last[b], box_last[b],
                                                              labels, gt_reg)
            preds.append(self._to_reg(refined[b]))
            targets.append(bbox_t[index[b]])
            weights.append(bbox_w[index[b]])
        pred, target, weight = torch.cat(preds), torch.cat(targets), torch.cat(weights)
        num_pos = max(float((weight[:, 0] > 0).sum()), 1.0)
        weight = weight * (self.code_weights * self.refine_mask).to(weight.dtype)
        finite = torch.isfinite(target).all(-1)
        return self.loss_refine(pred[finite], target[finite], weight[finite],
                                avg_factor=num_pos)

    # ------------------------------------------------------------------ predict
    def predict_by_feat(self, out: dict, metas: List[dict]) -> List[InstanceData]:
        """The last layer's boxes with the refined top-K put back, then ``SRCFUAVHead``'s
        decoding."""
        refine = out.get('refine')
        if refine is not None:
            last = out['bbox_preds'][-1]
            index = refine['index'][..., None].expand(-1, -1, last.shape[-1])
            last = last.scatter(1, index, refine['bbox'].to(last.dtype))
            out = dict(out, bbox_preds=list(out['bbox_preds'][:-1]) + [last])
        return super().predict_by_feat(out, metas)
