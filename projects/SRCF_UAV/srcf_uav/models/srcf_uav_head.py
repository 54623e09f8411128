"""``SRCFUAVHead``: query initialisation + transformer decoder + set losses (SparseBEV).

forward: ``query_init(key feats, radar, metas)`` -> initial queries; ``decoder(...)`` ->
per-layer ``cls_scores [(B, Q, C)]`` and ``bbox_preds [(B, Q, 10)]`` (query space).
loss: Hungarian matching per layer and sample, sigmoid focal classification loss and a
weighted L1 box loss on every layer (``d{i}.loss_*`` for the auxiliary layers,
``loss_cls`` / ``loss_bbox`` for the last), plus the proposal network's loss and, when
configured, ``RadarObjectness``'s (``loss_radar_obj``); with ``denoising``
(``QueryDenoising``, training only) noisy GT queries ride in front of the matching
queries, hidden from them, each trained on its own GT with the same focal + L1
losses on every layer (``dn{i}.loss_cls`` / ``dn{i}.loss_bbox``).
predict: the last layer through ``NMSFreeBBoxCoder``; with ``test_cfg.ray_refine`` the
boxes then take their bearing from the proposal heatmap (``HeatmapRayRefiner``) and, with
its ``score_weight`` > 0, their scores mix in the heatmap's peak there.

Regression space of the L1 loss and the matching cost: the query space of
``box_coding`` (``docs/model_design.md``) with, by default (``metric_centre=True``), the
normalised centre scaled back to metres (``cx_n * (x_max - x_min)``, ...). SparseBEV's L1
is on metric centres (DETR3D ``normalize_bbox``); on [0, 1] centres a 1 m error would
weigh ~1/50 of a 1 m/s velocity error over a ~50 m range. The offset cancels in the L1,
so this is a per-component scale only. ``metric_centre=False`` uses the query space as is.
"""
from typing import Dict, List, Optional, Sequence, Tuple

import torch
from mmdet.models.utils import multi_apply
from mmdet.utils import reduce_mean
from mmengine.model import BaseModule
from mmengine.structures import InstanceData
from torch import Tensor

from mmdet3d.registry import MODELS, TASK_UTILS
from mmdet3d.structures import LiDARInstance3DBoxes

from .box_coding import QUERY_DIM, lidar_to_query
from .proposal_head import input_shape_of
from .ray_utils import key_lidar2img
from .srcf_uav_decoder import decoder_geometry


@MODELS.register_module()
class SRCFUAVHead(BaseModule):
    """Detection head of SRCF-UAV.

    Args:
        num_classes (int): C.
        pc_range (sequence of 6 float): query-centre normalisation range.
        query_init (dict or None): config of the query initialisation
            (``RadarImageQueryInit``); None for a subclass whose ``forward`` makes its own
            queries (``BEVFormerHead``: no proposals, no proposal loss).
        decoder (dict): config of the decoder (``SRCFUAVDecoder``).
        loss_cls (dict): classification loss (``mmdet.FocalLoss``, sigmoid).
        loss_bbox (dict): regression loss (``mmdet.L1Loss``).
        code_weights (sequence of 10 float): per-component weights of the L1 loss, in
            query-space order (cx, cy, cz, log w, log l, log h, sin, cos, vx, vy).
        metric_centre (bool): centre components of the loss / matching in metres (see
            the module docstring).
        sync_cls_avg_factor (bool): average the classification loss by the number of
            positives reduced over GPUs (DETR-style).
        bbox_coder (dict): ``NMSFreeBBoxCoder`` config (``pc_range`` / ``num_classes`` /
            ``max_num`` / ``score_threshold`` filled from the head and ``test_cfg``).
        train_cfg (dict): ``assigner`` config (``UAVHungarianAssigner3D``) and
            ``num_matches_per_gt`` (default 1, the paper's one-to-one matching): k > 1
            repeats every GT k times before the Hungarian matching, so each GT gets its k
            cheapest distinct queries as positives (H-DETR's one-to-many trick on the same
            queries, as DETA does): k x the positives for a model trained for minutes, at
            the price of duplicates that the coder's ``circle_nms_radius`` removes.
        test_cfg (dict): ``max_num``, ``score_threshold``, ``post_center_range``,
            ``circle_nms_radius`` (the coder's); ``ray_refine`` (``HeatmapRayRefiner``
            config: ``window``, ``score_thr``, ``max_shift``, ``score_weight``; needs the
            query initialisation's proposal head; None = off).
        denoising (dict or None): ``QueryDenoising`` config (``num_groups``,
            ``centre_noise``, ``size_noise``; ``type`` / ``num_classes`` / ``pc_range`` /
            ``embed_dims`` filled from the head and ``query_init``); None = off.
    """

    # a subclass whose decoder takes no self-attention mask sets False (``denoising``)
    supports_denoising = True

    def __init__(self,
                 num_classes: int,
                 pc_range: Sequence[float],
                 query_init: Optional[dict],
                 decoder: dict,
                 loss_cls: dict = dict(type='mmdet.FocalLoss', use_sigmoid=True, gamma=2.0,
                                       alpha=0.25, loss_weight=2.0),
                 loss_bbox: dict = dict(type='mmdet.L1Loss', loss_weight=0.25),
                 code_weights: Sequence[float] = (2.0, 2.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0,
                                                  1.0, 1.0),
                 metric_centre: bool = True,
                 sync_cls_avg_factor: bool = True,
                 bbox_coder: dict = dict(type='NMSFreeBBoxCoder'),
                 train_cfg: Optional[dict] = None,
                 test_cfg: Optional[dict] = None,
                 denoising: Optional[dict] = None,
                 init_cfg: Optional[dict] = None) -> None:
        super().__init__(init_cfg=init_cfg)
        self.num_classes = num_classes
        self.pc_range = [float(v) for v in pc_range]
        self.train_cfg = train_cfg or {}
        self.test_cfg = test_cfg or {}
        self.metric_centre = metric_centre
        self.sync_cls_avg_factor = sync_cls_avg_factor

        self.query_init = MODELS.build(query_init) if query_init is not None else None
        self.decoder = MODELS.build(decoder)
        self.loss_cls = MODELS.build(loss_cls)
        self.loss_bbox = MODELS.build(loss_bbox)
        assert getattr(self.loss_cls, 'use_sigmoid', True), 'sigmoid classification only'
        assert len(code_weights) == 10, 'code_weights needs 10 values (query space)'
        self.register_buffer('code_weights', torch.tensor(code_weights, dtype=torch.float32),
                             persistent=False)
        extent = torch.ones(10)
        if metric_centre:
            pcr = torch.tensor(self.pc_range)
            extent[:3] = pcr[3:] - pcr[:3]
        self.register_buffer('reg_scale', extent, persistent=False)

        assigner = self.train_cfg.get(
            'assigner', dict(type='UAVHungarianAssigner3D',
                             cls_cost=dict(type='mmdet.FocalLossCost', weight=2.0),
                             reg_cost_weight=0.25))
        self.assigner = TASK_UTILS.build(assigner)
        self.num_matches_per_gt = int(self.train_cfg.get('num_matches_per_gt', 1))
        assert self.num_matches_per_gt >= 1, 'num_matches_per_gt >= 1'

        coder = dict(bbox_coder)
        coder.setdefault('pc_range', self.pc_range)
        coder.setdefault('num_classes', num_classes)
        for key in ('max_num', 'score_threshold', 'post_center_range', 'circle_nms_radius'):
            if key in self.test_cfg:
                coder[key] = self.test_cfg[key]
        self.bbox_coder = TASK_UTILS.build(coder)
        self.ray_refiner = None
        if self.test_cfg.get('ray_refine'):
            if getattr(self.query_init, 'proposal_head', None) is None:
                raise ValueError(f'{type(self).__name__}: test_cfg.ray_refine needs the '
                                 'query initialisation\'s proposal head')
            self.ray_refiner = TASK_UTILS.build(
                dict(dict(type='HeatmapRayRefiner'), **self.test_cfg['ray_refine']))
        self.denoising = None
        if denoising:
            if not self.supports_denoising:
                raise ValueError(f'{type(self).__name__} has no query denoising: its '
                                 'decoder takes no self-attention mask (set denoising=None)')
            dn = dict(denoising)
            dn.setdefault('type', 'QueryDenoising')
            dn.setdefault('num_classes', num_classes)
            dn.setdefault('pc_range', self.pc_range)
            if self.query_init is not None:
                dn.setdefault('embed_dims', self.query_init.embed_dims)
            self.denoising = MODELS.build(dn)

    # ------------------------------------------------------------------ forward
    def forward(self, mlvl_feats: List[Tensor], radar, metas: List[dict],
                dn: Optional[dict] = None) -> dict:
        """Args:
            mlvl_feats (list[Tensor]): per FPN level ``(B, V, C, H_l, W_l)``, key frame's
                camera(s) first.
            radar (RadarFeatures or None): encoded radar points.
            metas (list[dict]): per sample, the metainfo plus the tensors the modules use
                (``lidar2img`` (V, 4, 4), ``time_diff`` (V,), ``radar_origin`` (3,)),
                see ``SRCFUAV._build_metas``.
            dn (dict, optional): ``QueryDenoising`` output (training).

        Returns:
            dict: ``cls_scores`` / ``bbox_preds`` per-layer lists of the matching queries,
            ``init`` (the query_init output, incl. ``proposal``); with ``dn`` also ``dn``
            and its ``dn_cls_scores`` / ``dn_bbox_preds`` per layer.
        """
        key_feats = [f[:, 0] for f in mlvl_feats]
        init = self.query_init(key_feats, radar, metas)
        geometry = self.geometry(metas, init['query_bbox'].device)
        query_bbox, query_feat, attn_mask, num_dn = self.with_dn(
            dn, init['query_bbox'], init['query_feat'])
        cls_scores, bbox_preds = self.decoder(
            query_bbox=query_bbox, query_feat=query_feat, mlvl_feats=mlvl_feats,
            radar=radar, metas=metas, geometry=geometry, attn_mask=attn_mask)
        return self.split_dn(dict(init=init), cls_scores, bbox_preds, dn, num_dn)

    # ------------------------------------------------------------------ denoising
    def with_dn(self, dn: Optional[dict], query_bbox: Tensor, query_feat: Tensor
                ) -> Tuple[Tensor, Tensor, Optional[Tensor], int]:
        """The decoder's queries and self-attention mask: ``QueryDenoising.prepend``."""
        if dn is None:
            return query_bbox, query_feat, None, 0
        return self.denoising.prepend(dn, query_bbox, query_feat)

    @staticmethod
    def split_dn(out: dict, cls_scores: List[Tensor], bbox_preds: List[Tensor],
                 dn: Optional[dict], num_dn: int) -> dict:
        """``out`` with the matching queries' ``cls_scores`` / ``bbox_preds`` per layer
        and, with ``dn``, the first ``num_dn`` (the DN queries') as ``dn_*``."""
        out.update(cls_scores=[c[:, num_dn:] for c in cls_scores],
                   bbox_preds=[b[:, num_dn:] for b in bbox_preds])
        if dn is not None:
            out.update(dn=dn, dn_cls_scores=[c[:, :num_dn] for c in cls_scores],
                       dn_bbox_preds=[b[:, :num_dn] for b in bbox_preds])
        return out

    def dn_loss(self, out: dict) -> Dict[str, Tensor]:
        """Focal + L1 of the denoising queries on every layer, each on its own GT (fp32)."""
        dn = out['dn']
        valid = dn['valid'].reshape(-1)
        labels = torch.where(valid, dn['labels'].reshape(-1),
                             torch.full_like(valid, self.num_classes, dtype=torch.long))
        num = max(float(valid.sum()), 1.0)
        weights = valid[:, None].float() * self.code_weights
        target = self._to_reg(dn['target'].reshape(-1, QUERY_DIM))
        losses = dict()
        for i, (c, b) in enumerate(zip(out['dn_cls_scores'], out['dn_bbox_preds'])):
            c = c.float().reshape(-1, self.num_classes)
            pred = self._to_reg(b.float().reshape(-1, b.shape[-1]))
            losses[f'dn{i}.loss_cls'] = self.loss_cls(c, labels, valid.float(),
                                                      avg_factor=num)
            losses[f'dn{i}.loss_bbox'] = self.loss_bbox(pred, target, weights,
                                                        avg_factor=num)
        return losses

    def geometry(self, metas: List[dict], device) -> dict:
        """Per-batch projection and timing tensors for the decoder (``decoder_geometry``)."""
        return decoder_geometry(metas, device, getattr(self.decoder, 'num_images', None))

    # ------------------------------------------------------------------ targets
    def _to_reg(self, q10: Tensor) -> Tensor:
        """Query space -> the regression space of the loss and the matching cost."""
        return q10 * self.reg_scale.to(q10.dtype)

    def _get_target_single(self, cls_score: Tensor, bbox_pred: Tensor, gt_labels: Tensor,
                           gt_reg: Tensor) -> Tuple[Tensor, ...]:
        num_q = cls_score.shape[0]
        k = self.num_matches_per_gt
        if k > 1:       # one-to-many: each GT k times (at most Q matches in all)
            k = max(1, min(k, num_q // max(gt_reg.shape[0], 1)))
            gt_reg, gt_labels = gt_reg.repeat(k, 1), gt_labels.repeat(k)
        assign = self.assigner.assign(self._to_reg(bbox_pred.detach()), cls_score.detach(),
                                      gt_reg, gt_labels)
        pos = torch.nonzero(assign.gt_inds > 0, as_tuple=False).squeeze(-1)
        labels = gt_labels.new_full((num_q,), self.num_classes)
        label_weights = cls_score.new_ones(num_q)
        bbox_targets = bbox_pred.new_zeros(num_q, bbox_pred.shape[-1])
        bbox_weights = bbox_pred.new_zeros(num_q, bbox_pred.shape[-1])
        if pos.numel() > 0:
            matched = assign.gt_inds[pos] - 1
            labels[pos] = gt_labels[matched]
            bbox_targets[pos] = gt_reg[matched]
            bbox_weights[pos] = 1.0
        return labels, label_weights, bbox_targets, bbox_weights, pos.numel()

    def loss_by_layer(self, cls_scores: Tensor, bbox_preds: Tensor,
                      gt_labels_list: List[Tensor], gt_reg_list: List[Tensor]
                      ) -> Tuple[Tensor, Tensor]:
        """Losses of one decoder layer: ``cls_scores (B, Q, C)``, ``bbox_preds (B, Q, 10)``."""
        labels, label_w, bbox_t, bbox_w, num_pos = multi_apply(
            self._get_target_single, list(cls_scores), list(bbox_preds), gt_labels_list,
            gt_reg_list)
        labels = torch.cat(labels)
        label_w = torch.cat(label_w)
        bbox_t = torch.cat(bbox_t)
        bbox_w = torch.cat(bbox_w)

        cls_flat = cls_scores.reshape(-1, self.num_classes)
        num_total_pos = cls_flat.new_tensor([float(sum(num_pos))])
        cls_avg = num_total_pos
        if self.sync_cls_avg_factor:
            cls_avg = reduce_mean(cls_avg)
        cls_avg = max(float(cls_avg), 1.0)
        loss_cls = self.loss_cls(cls_flat, labels, label_w, avg_factor=cls_avg)

        num_total_pos = max(float(reduce_mean(num_total_pos)), 1.0)
        pred = self._to_reg(bbox_preds.reshape(-1, bbox_preds.shape[-1]))
        weights = bbox_w * self.code_weights.to(bbox_w.dtype)
        finite = torch.isfinite(bbox_t).all(dim=-1)
        loss_bbox = self.loss_bbox(pred[finite], bbox_t[finite], weights[finite],
                                   avg_factor=num_total_pos)
        return loss_cls, loss_bbox

    def loss(self, mlvl_feats: List[Tensor], radar, metas: List[dict],
             batch_gt_instances_3d: List[InstanceData],
             batch_gt_instances: Optional[List[InstanceData]] = None) -> Dict[str, Tensor]:
        dn = None
        if self.denoising is not None and self.training:
            dn = self.denoising(batch_gt_instances_3d, mlvl_feats[0].device)
        # a head without denoising (supports_denoising=False) has no ``dn`` argument
        out = self(mlvl_feats, radar, metas) if dn is None else \
            self(mlvl_feats, radar, metas, dn=dn)
        return self.loss_by_feat(out, metas, batch_gt_instances_3d, batch_gt_instances)

    def loss_by_feat(self, out: dict, metas: List[dict],
                     batch_gt_instances_3d: List[InstanceData],
                     batch_gt_instances: Optional[List[InstanceData]] = None
                     ) -> Dict[str, Tensor]:
        # the losses in fp32 also under bf16 autocast (UAVBf16OptimWrapper): matching,
        # targets and the focal / L1 sums need fp32's mantissa
        with torch.autocast(out['bbox_preds'][-1].device.type, enabled=False):
            return self._loss_by_feat_fp32(out, metas, batch_gt_instances_3d,
                                           batch_gt_instances)

    def _loss_by_feat_fp32(self, out: dict, metas: List[dict],
                           batch_gt_instances_3d: List[InstanceData],
                           batch_gt_instances: Optional[List[InstanceData]] = None
                           ) -> Dict[str, Tensor]:
        cls_scores = [c.float() for c in out['cls_scores']]
        bbox_preds = [b.float() for b in out['bbox_preds']]
        device = bbox_preds[-1].device
        gt_labels_list, gt_reg_list = [], []
        for gt in batch_gt_instances_3d:
            boxes = gt.bboxes_3d
            boxes = boxes.tensor if hasattr(boxes, 'tensor') else boxes
            boxes = boxes.to(device=device, dtype=torch.float32)
            if boxes.shape[0] == 0:
                gt_reg_list.append(boxes.new_zeros(0, 10))
            else:
                gt_reg_list.append(self._to_reg(lidar_to_query(boxes, self.pc_range)))
            gt_labels_list.append(gt.labels_3d.to(device).long())

        losses = dict()
        num_layers = len(cls_scores)
        for i, (cls_i, box_i) in enumerate(zip(cls_scores, bbox_preds)):
            loss_cls, loss_bbox = self.loss_by_layer(cls_i, box_i, gt_labels_list,
                                                     gt_reg_list)
            prefix = '' if i == num_layers - 1 else f'd{i}.'
            losses[f'{prefix}loss_cls'] = loss_cls
            losses[f'{prefix}loss_bbox'] = loss_bbox

        proposal = out.get('init', {}).get('proposal')
        if proposal is not None:
            proposal = {k: v.float() if isinstance(v, Tensor) and v.is_floating_point()
                        else v for k, v in proposal.items()}
        if proposal is not None and batch_gt_instances is not None:
            gts_2d = [self._valid_2d(g, device) for g in batch_gt_instances]
            for k, v in self.query_init.loss(proposal, gts_2d, metas).items():
                losses[k if k.startswith('proposal') else f'proposal.{k}'] = v
        objectness = out.get('init', {}).get('radar_objectness')
        if objectness is not None:
            centres = [self._gt_centres(gt, device) for gt in batch_gt_instances_3d]
            losses.update(self.query_init.objectness_loss(objectness, centres))
        if out.get('dn') is not None:
            losses.update(self.dn_loss(out))
        self._check_finite(losses, metas)
        return losses

    @staticmethod
    def _check_finite(losses: Dict[str, Tensor], metas: List[dict]) -> None:
        """Raise on a NaN / inf loss instead of training on: a diverging run (lr, bf16) or a
        bad sample must stop where it happens, naming the loss and the batch's samples."""
        bad = sorted(k for k, v in losses.items() if not bool(torch.isfinite(v).all()))
        if bad:
            samples = [m.get('sample_idx', m.get('token', i)) for i, m in enumerate(metas)]
            values = {k: float(losses[k].detach().float().sum()) for k in bad}
            raise FloatingPointError(f'non-finite loss {values} in the batch of samples '
                                     f'{samples}')

    def _refine(self, bboxes, scores: Tensor, heatmap: Tensor, offset: Tensor, meta: dict):
        """``bboxes`` moved and ``scores`` rescored by ``HeatmapRayRefiner`` (gravity
        centres, key image)."""
        if len(bboxes) == 0:
            return bboxes, scores
        old = bboxes.gravity_center
        l2i = key_lidar2img(meta, heatmap.device)
        new, _, peak = self.ray_refiner(old, heatmap.float(), offset.float(), l2i,
                                        input_shape_of(meta))
        t = bboxes.tensor.clone()
        t[:, :3] = t[:, :3] + (new - old).to(t.dtype)
        return type(bboxes)(t, box_dim=bboxes.box_dim), self.ray_refiner.rescore(scores, peak)

    @staticmethod
    def _gt_centres(gt: InstanceData, device) -> Tensor:
        """(G, 3) gravity centres of a sample's GT boxes (mmdet3d's box structure)."""
        boxes = gt.bboxes_3d
        if not hasattr(boxes, 'gravity_center'):
            boxes = torch.as_tensor(boxes, dtype=torch.float32)
            boxes = LiDARInstance3DBoxes(boxes, box_dim=boxes.shape[-1])
        return boxes.gravity_center.to(device=device, dtype=torch.float32)

    @staticmethod
    def _valid_2d(gt: InstanceData, device) -> InstanceData:
        """2D GT boxes of the key image without the zero-area ones (outside the crop)."""
        bboxes = gt.bboxes
        bboxes = bboxes.tensor if hasattr(bboxes, 'tensor') else torch.as_tensor(bboxes)
        bboxes = bboxes.to(device=device, dtype=torch.float32).reshape(-1, 4)
        keep = ((bboxes[:, 2] - bboxes[:, 0]) > 0) & ((bboxes[:, 3] - bboxes[:, 1]) > 0)
        out = InstanceData()
        out.bboxes = bboxes[keep]
        out.labels = torch.as_tensor(gt.labels).to(device).long().reshape(-1)[keep]
        return out

    # ------------------------------------------------------------------ predict
    def predict(self, mlvl_feats: List[Tensor], radar, metas: List[dict]
                ) -> List[InstanceData]:
        out = self(mlvl_feats, radar, metas)
        return self.predict_by_feat(out, metas)

    def predict_by_feat(self, out: dict, metas: List[dict]) -> List[InstanceData]:
        decoded = self.bbox_coder.decode(out['cls_scores'][-1], out['bbox_preds'][-1])
        proposal = None
        if self.ray_refiner is not None:
            proposal = (out.get('init') or {}).get('proposal')
            if proposal is None:
                raise ValueError('test_cfg.ray_refine: the outputs hold no proposal heatmap '
                                 "(out['init']['proposal'])")
        results = []
        for b, (dec, meta) in enumerate(zip(decoded, metas)):
            res = InstanceData()
            box_type = meta.get('box_type_3d')
            bboxes, scores = dec['bboxes'], dec['scores']
            if proposal is not None:
                bboxes, scores = self._refine(bboxes, scores, proposal['heatmap'][b],
                                              proposal['offset'][b], meta)
            if box_type is not None and not isinstance(bboxes, box_type):
                bboxes = box_type(bboxes.tensor, box_dim=bboxes.box_dim)
            res.bboxes_3d = bboxes
            res.scores_3d = scores
            res.labels_3d = dec['labels']
            results.append(res)
        return results
