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
size_noise)``, training only): ``num_groups`` copies of every GT box, the centre moved by
a uniform ``[-centre_noise, centre_noise]`` m per axis and the log sizes by
``[-size_noise, size_noise]``, yaw / velocity kept, feature = a learned class embedding,
are put in front of the matching queries. The self-attention mask keeps each group to
itself and hides all of them from the matching queries (and the padding slots of samples
with fewer GTs from everyone); each denoising query is trained on its own GT (no matching)
with the same focal + L1 losses, on every layer (``dn{i}.loss_cls`` / ``dn{i}.loss_bbox``).
"""
from typing import Dict, List, Optional

import torch
from mmdet3d.registry import MODELS
from mmengine.structures import InstanceData
from torch import Tensor, nn

from .box_coding import COS, QUERY_DIM, lidar_to_query
from .ray_utils import project_points
from .srcf_uav_head import SRCFUAVHead

__all__ = ['RaCFormerHead']


@MODELS.register_module()
class RaCFormerHead(SRCFUAVHead):
    """Args (besides ``SRCFUAVHead``'s; ``query_init`` a ``PolarQueryInit``, ``decoder``
    a ``RaCFormerDecoder``):
        view_transform (dict): ``LSSViewTransform`` config.
        loss_depth (dict or None): the depth loss (None = off).
        denoising (dict or None): ``num_groups``, ``centre_noise`` (m), ``size_noise``
            (log) of the query denoising (module docstring); None = off.
    """

    def __init__(self,
                 view_transform: dict,
                 loss_depth: Optional[dict] = dict(type='mmdet.CrossEntropyLoss',
                                                   use_sigmoid=False, loss_weight=2.0),
                 denoising: Optional[dict] = None,
                 **kwargs) -> None:
        super().__init__(**kwargs)
        self.view_transform = MODELS.build(view_transform)
        self.loss_depth = MODELS.build(loss_depth) if loss_depth is not None else None
        self.denoising = dict(denoising) if denoising else None
        if self.denoising is not None:
            assert int(self.denoising['num_groups']) >= 1
            self.dn_embed = nn.Embedding(self.num_classes, self.query_init.embed_dims)

    # ------------------------------------------------------------------ denoising
    def dn_queries(self, batch_gt_instances_3d: List[InstanceData], device) -> Optional[dict]:
        """Noisy GT queries: ``query_bbox (B, G*M, 10)``, ``query_feat (B, G*M, C)``,
        ``target (B, G*M, 10)`` (regression space), ``labels (B, G*M)``, ``valid (B, G*M)``
        (M = the batch's largest GT count; group-major), or None without GTs."""
        G = int(self.denoising['num_groups'])
        cn, sn = float(self.denoising['centre_noise']), float(self.denoising['size_noise'])
        q10 = []
        for gt in batch_gt_instances_3d:
            boxes = gt.bboxes_3d
            boxes = boxes.tensor if hasattr(boxes, 'tensor') else boxes
            boxes = boxes.to(device=device, dtype=torch.float32)
            q10.append(lidar_to_query(boxes, self.pc_range) if len(boxes)
                       else boxes.new_zeros(0, QUERY_DIM))
        M = max(q.shape[0] for q in q10)
        if M == 0:
            return None
        B = len(q10)
        clean = torch.zeros(B, M, QUERY_DIM, device=device)
        clean[..., COS] = 1.0                                 # a padding slot's yaw 0
        labels = torch.zeros(B, M, dtype=torch.long, device=device)
        valid = torch.zeros(B, M, dtype=torch.bool, device=device)
        for b, (q, gt) in enumerate(zip(q10, batch_gt_instances_3d)):
            clean[b, :len(q)] = q
            labels[b, :len(q)] = gt.labels_3d.to(device).long()
            valid[b, :len(q)] = True
        clean, labels, valid = (t.repeat(1, G, *[1] * (t.dim() - 2))
                                for t in (clean, labels, valid))
        extent = torch.tensor(self.pc_range[3:], device=device) - \
            torch.tensor(self.pc_range[:3], device=device)
        noisy = clean.clone()
        noisy[..., :3] = (clean[..., :3] + (torch.rand_like(clean[..., :3]) * 2 - 1) * cn
                          / extent).clamp(1e-3, 1 - 1e-3)
        noisy[..., 3:6] = clean[..., 3:6] + (torch.rand_like(clean[..., 3:6]) * 2 - 1) * sn
        return dict(query_bbox=noisy, query_feat=self.dn_embed(labels),
                    target=self._to_reg(clean), labels=labels, valid=valid)

    @staticmethod
    def dn_attn_mask(valid: Tensor, num_groups: int, num_queries: int) -> Tensor:
        """``(B, G*M + Q, G*M + Q)`` bool, True = blocked (module docstring)."""
        B, GM = valid.shape
        M = GM // num_groups
        n = GM + num_queries
        group = torch.arange(GM, device=valid.device) // M
        mask = torch.zeros(B, n, n, dtype=torch.bool, device=valid.device)
        mask[:, :GM, :GM] = group[:, None] != group[None]       # other groups
        mask[:, GM:, :GM] = True                                # matching queries: no DN
        mask[:, :, :GM] |= ~valid[:, None, :]                   # padding slots
        eye = torch.eye(n, dtype=torch.bool, device=valid.device)
        return mask & ~eye                                      # a row never all blocked

    # ------------------------------------------------------------------ forward
    def forward(self, mlvl_feats: List[Tensor], radar, metas: List[dict],
                dn: Optional[dict] = None) -> dict:
        """As ``SRCFUAVHead.forward``; ``radar`` a ``RadarBEVFeatures`` (or None); ``dn``
        the ``dn_queries`` (training).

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
        bevs = dict(lss=lss['bev'], radar=getattr(radar, 'bev', None))
        query_bbox, query_feat, attn_mask, num_dn = init['query_bbox'], init['query_feat'], \
            None, 0
        if dn is not None:
            num_dn = dn['query_bbox'].shape[1]
            query_bbox = torch.cat([dn['query_bbox'].to(query_bbox.dtype), query_bbox], 1)
            query_feat = torch.cat([dn['query_feat'].to(query_feat.dtype), query_feat], 1)
            attn_mask = self.dn_attn_mask(dn['valid'], int(self.denoising['num_groups']),
                                          init['query_bbox'].shape[1])
        cls_scores, bbox_preds = self.decoder(
            query_bbox=query_bbox, query_feat=query_feat, mlvl_feats=mlvl_feats,
            metas=metas, bevs=bevs, geometry=geometry, attn_mask=attn_mask)
        out = dict(cls_scores=[c[:, num_dn:] for c in cls_scores],
                   bbox_preds=[b[:, num_dn:] for b in bbox_preds], init=init,
                   depth_logits=lss['depth_logits'], depth_stride=lss['stride'], bevs=bevs)
        if dn is not None:
            out.update(dn=dn, dn_cls_scores=[c[:, :num_dn] for c in cls_scores],
                       dn_bbox_preds=[b[:, :num_dn] for b in bbox_preds])
        return out

    def loss(self, mlvl_feats: List[Tensor], radar, metas: List[dict],
             batch_gt_instances_3d: List[InstanceData],
             batch_gt_instances: Optional[List[InstanceData]] = None) -> Dict[str, Tensor]:
        dn = None
        if self.denoising is not None and self.training:
            dn = self.dn_queries(batch_gt_instances_3d, mlvl_feats[0].device)
        out = self(mlvl_feats, radar, metas, dn)
        return self.loss_by_feat(out, metas, batch_gt_instances_3d, batch_gt_instances)

    def dn_loss(self, out: dict) -> Dict[str, Tensor]:
        """Focal + L1 of the denoising queries on every layer (their own GT)."""
        dn = out['dn']
        valid = dn['valid'].reshape(-1)
        labels = torch.where(valid, dn['labels'].reshape(-1),
                             torch.full_like(valid, self.num_classes, dtype=torch.long))
        num = max(float(valid.sum()), 1.0)
        weights = valid[:, None].float() * self.code_weights
        losses = dict()
        for i, (c, b) in enumerate(zip(out['dn_cls_scores'], out['dn_bbox_preds'])):
            c = c.float().reshape(-1, self.num_classes)
            pred = self._to_reg(b.float().reshape(-1, b.shape[-1]))
            losses[f'dn{i}.loss_cls'] = self.loss_cls(c, labels, valid.float(),
                                                      avg_factor=num)
            losses[f'dn{i}.loss_bbox'] = self.loss_bbox(pred, dn['target'].reshape(-1, QUERY_DIM),
                                                        weights, avg_factor=num)
        return losses

    # ------------------------------------------------------------------ depth loss
    def depth_targets(self, out: dict, metas: List[dict],
                      batch_gt_instances_3d: List[InstanceData]):
        """GT cells and bins: ``(b, row, col, bin)`` long tensors of the GT centres that
        project into the depth map with a depth inside ``depth_range``."""
        logits = out['depth_logits']
        B, _, h, w = logits.shape
        sy, sx = out['depth_stride']
        vt = self.view_transform
        l2i = torch.stack([torch.as_tensor(m['lidar2img']).reshape(-1, 4, 4)[0]
                           for m in metas]).to(logits.device, torch.float32)
        idx = [[] for _ in range(4)]
        for b, gt in enumerate(batch_gt_instances_3d):
            boxes = gt.bboxes_3d
            if len(boxes) == 0:
                continue
            centre = boxes.gravity_center if hasattr(boxes, 'gravity_center') else boxes[:, :3]
            centre = centre.to(logits.device, torch.float32)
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
        if out.get('dn') is not None:
            with torch.autocast(out['dn']['target'].device.type, enabled=False):
                losses.update(self.dn_loss(out))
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
