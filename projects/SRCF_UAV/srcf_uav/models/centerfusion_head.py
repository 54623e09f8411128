"""``CenterFusionHead``: the CenterFusion baseline (Nabati & Qi, WACV 2021;
``shared/reference/baselines.md`` section 2), written from its description, as a
``pts_bbox_head`` of ``SRCFUAV`` (same ``loss`` / ``predict`` interface as ``SRCFUAVHead``).

1. A monocular CenterNet on ONE feature level of the key image (``feat_level``; stride 4
   in the configs as CenterFusion's): primary heads ``heatmap``, ``offset``, ``wh``,
   ``depth`` (output ``1 / sigmoid(x) - 1``, L1), ``rot`` (CenterNet's 8-channel multibin:
   2 bins x (2 logits, sin, cos)), ``dims`` (l, w, h metres, L1) and ``amodal`` (the 3D
   centre's projection minus the integer 2D-box-centre cell).
2. ``FrustumRadarAssociation`` matches radar points to objects (training: the GT boxes;
   test: the top-K primary detections) and paints 3 channels into a feature-resolution map.
3. Secondary heads (``num_sec_convs`` convs each) on ``concat(features, painted map)``:
   ``depth_sec``, ``rot_sec``, ``velocity`` (vx, vy platform frame); at test time they
   replace ``depth`` / ``rot``. CenterFusion's nuScenes attribute head has no counterpart.
4. Decoding: the amodal centre pixel is unprojected at its depth with the key view's
   ``lidar2img``; yaw from the observation angle; ``LiDARInstance3DBoxes`` (box_dim 9,
   z = box bottom).

Rotation. CenterNet regresses the observation angle ``alpha = rot_y - atan2(x, z)`` (yaw
relative to the viewing ray, what the appearance shows) about the camera's vertical axis.
Our camera may be pitched and the yaw is about the platform's z (``docs/model_design.md``),
so here ``alpha = s * (yaw - phi)`` with ``phi`` the platform-frame azimuth of the ray from
the camera centre to the object and ``s = sign(det lidar2img[:3, :3])`` (-1 for a
horizontally flipped image, which mirrors the appearance; the 3D scene is not flipped by
``UAVImageAug3D``). Decoding inverts it: ``yaw = phi + s * alpha``.

Targets come from the GT 3D boxes and the key view's ``lidar2img`` (after augmentation):
the 3D centre's projection and camera depth are those the pipeline's ``centers_2d`` /
``depths`` hold (the converter projects the same centre with the same pinhole K), and the
2D boxes are ``gt_2d.bboxes`` (aligned with the 3D instances) or, for a sample without
them, the projected 3D corners clipped to the image.

Pixel convention (mmdet's CenterNet, ``UAVProposalHead``): feature coordinate = input
pixel / stride, the heatmap peak is the integer cell, offsets are measured from its corner.

Symbols: B batch, C feature channels, H x W the feature level, M GT objects per sample
(padded), K top-K detections, NB rotation bins.
"""
import math
from typing import Dict, List, Optional, Sequence

import torch
import torch.nn.functional as F
from mmdet3d.models.layers import circle_nms
from mmdet3d.registry import MODELS
from mmdet3d.structures import LiDARInstance3DBoxes, limit_period
from mmdet.models.utils import (gaussian_radius, gen_gaussian_target, get_local_maximum,
                                get_topk_from_heatmap, transpose_and_gather_feat)
from mmengine.model import BaseModule, bias_init_with_prob
from mmengine.structures import InstanceData
from torch import Tensor, nn

from .proposal_head import input_shape_of
from .ray_utils import key_lidar2img, project_points
from .srcf_uav_head import SRCFUAVHead

BOX_DIM = 9


# ----------------------------------------------------------------------------- geometry
def unproject(uv: Tensor, depth: Tensor, lidar2img: Tensor) -> Tensor:
    """Pixels ``(B, K, 2)`` at camera depths ``(B, K)`` -> platform points ``(B, K, 3)``:
    ``M X + t = d [u, v, 1]`` with ``lidar2img = [[M, t], [0, 1]]`` ``(B, 4, 4)``."""
    M, t = lidar2img[:, None, :3, :3], lidar2img[:, None, :3, 3]
    rhs = torch.cat([uv * depth[..., None], depth[..., None]], -1) - t
    return torch.linalg.solve(M, rhs[..., None]).squeeze(-1)


def view_azimuth(xyz: Tensor, lidar2img: Tensor) -> Tensor:
    """Platform-frame azimuth ``(B, K)`` of the ray from the camera centre
    (``-M^-1 t``) to ``xyz (B, K, 3)``."""
    C = -torch.linalg.solve(lidar2img[:, :3, :3], lidar2img[:, :3, 3:]).squeeze(-1)
    d = xyz - C[:, None]
    return torch.atan2(d[..., 1], d[..., 0])


def flip_sign(lidar2img: Tensor) -> Tensor:
    """``(B,)`` +1, or -1 for a mirrored (horizontally flipped) image."""
    s = torch.sign(torch.det(lidar2img[:, :3, :3]))
    return torch.where(s == 0, torch.ones_like(s), s)


def _conv_head(in_ch: int, mid_ch: int, out_ch: int, num_convs: int) -> nn.Sequential:
    """CenterNet head: 3x3 conv + ReLU, (num_convs - 1) x (1x1 conv + ReLU), 1x1 out."""
    layers = [nn.Conv2d(in_ch, mid_ch, 3, padding=1), nn.ReLU(inplace=True)]
    for _ in range(num_convs - 1):
        layers += [nn.Conv2d(mid_ch, mid_ch, 1), nn.ReLU(inplace=True)]
    layers.append(nn.Conv2d(mid_ch, out_ch, 1))
    return nn.Sequential(*layers)


@MODELS.register_module()
class CenterFusionHead(BaseModule):
    """CenterFusion head (see the module docstring).

    Args:
        num_classes (int): heatmap classes.
        in_channels (int): C of the feature level.
        feat_level (int): FPN level of the key view the head runs on.
        head_channels (int): hidden width of the primary heads (CenterFusion: 256).
        sec_head_channels (int): hidden width of the secondary heads.
        num_sec_convs (int): convs of each secondary head before its output conv (3).
        rot_bin_centres (sequence of float): multibin centres (CenterNet: -pi/2, pi/2).
        rot_bin_half_width (float): an angle is in bin k when within this of its centre
            (CenterNet: 2 pi / 3, i.e. the bins overlap by pi / 3 on each side).
        gaussian_overlap (float): ``gaussian_radius``'s min_overlap (mmdet CenterNet: 0.3).
        depth_eps (float): ``1 / (sigmoid + eps) - 1`` (CenterNet: 1e-6).
        depth_init (float): depth (m) the depth heads output at initialisation, through
            their output bias ``-ln(depth_init)`` (CenterNet: bias 0, i.e. 1 m; a prior
            near the data's depths saves a from-scratch run the first epochs).
        min_depth (float): objects nearer the camera than this (m) get no target.
        association (dict): ``FrustumRadarAssociation`` config.
        loss_heatmap (dict): ``mmdet.GaussianFocalLoss``.
        loss_offset / loss_wh / loss_depth / loss_dims / loss_amodal / loss_velocity
            (dict): ``mmdet.L1Loss`` configs (the secondary depth uses ``loss_depth``).
        loss_rot_weight (float): weight of the multibin loss (cross-entropy per bin +
            smooth L1 on sin / cos inside the bin; mmdet has no multibin loss).
        train_cfg (dict, optional): unused (no assigner: CenterNet's targets).
        test_cfg (dict): ``topk`` (detections associated and decoded, 100),
            ``local_maximum_kernel`` (3, the heatmap NMS), ``score_threshold``,
            ``max_num``, ``circle_nms_radius`` (optional BEV circle NMS, m).
    """

    def __init__(self,
                 num_classes: int,
                 in_channels: int,
                 feat_level: int = 0,
                 head_channels: int = 64,
                 sec_head_channels: int = 64,
                 num_sec_convs: int = 3,
                 rot_bin_centres: Sequence[float] = (-0.5 * math.pi, 0.5 * math.pi),
                 rot_bin_half_width: float = 2.0 * math.pi / 3.0,
                 gaussian_overlap: float = 0.3,
                 depth_eps: float = 1e-6,
                 depth_init: float = 1.0,
                 min_depth: float = 0.1,
                 association: dict = dict(type='FrustumRadarAssociation'),
                 loss_heatmap: dict = dict(type='mmdet.GaussianFocalLoss', loss_weight=1.0),
                 loss_offset: dict = dict(type='mmdet.L1Loss', loss_weight=1.0),
                 loss_wh: dict = dict(type='mmdet.L1Loss', loss_weight=0.1),
                 loss_depth: dict = dict(type='mmdet.L1Loss', loss_weight=1.0),
                 loss_dims: dict = dict(type='mmdet.L1Loss', loss_weight=1.0),
                 loss_amodal: dict = dict(type='mmdet.L1Loss', loss_weight=1.0),
                 loss_velocity: dict = dict(type='mmdet.L1Loss', loss_weight=1.0),
                 loss_rot_weight: float = 1.0,
                 train_cfg: Optional[dict] = None,
                 test_cfg: Optional[dict] = None,
                 init_cfg: Optional[dict] = None) -> None:
        super().__init__(init_cfg=init_cfg)
        self.num_classes = num_classes
        self.feat_level = feat_level
        self.rot_bin_centres = [float(c) for c in rot_bin_centres]
        self.rot_bin_half_width = float(rot_bin_half_width)
        self.num_bins = len(self.rot_bin_centres)
        self.gaussian_overlap = gaussian_overlap
        self.depth_eps = depth_eps
        assert depth_init > 0, 'depth_init must be > 0 (m)'
        self.depth_init = float(depth_init)
        self.min_depth = min_depth
        self.train_cfg = train_cfg or {}
        self.test_cfg = test_cfg or {}
        rot_ch = 4 * self.num_bins
        self.primary_channels = dict(heatmap=num_classes, offset=2, wh=2, depth=1,
                                     rot=rot_ch, dims=3, amodal=2)
        self.secondary_channels = dict(depth_sec=1, rot_sec=rot_ch, velocity=2)
        self.primary = nn.ModuleDict({k: _conv_head(in_channels, head_channels, c, 1)
                                      for k, c in self.primary_channels.items()})
        self.association = MODELS.build(association)
        sec_in = in_channels + self.association.num_channels
        self.secondary = nn.ModuleDict({
            k: _conv_head(sec_in, sec_head_channels, c, num_sec_convs)
            for k, c in self.secondary_channels.items()})
        self.loss_heatmap = MODELS.build(loss_heatmap)
        self.loss_offset = MODELS.build(loss_offset)
        self.loss_wh = MODELS.build(loss_wh)
        self.loss_depth = MODELS.build(loss_depth)
        self.loss_dims = MODELS.build(loss_dims)
        self.loss_amodal = MODELS.build(loss_amodal)
        self.loss_velocity = MODELS.build(loss_velocity)
        self.loss_rot_weight = loss_rot_weight
        self._init_output_biases()

    def _init_output_biases(self) -> None:
        # CenterNet's prior: heatmap bias -2.19 (p = 0.1), regression biases 0; depth
        # heads: sigmoid(-ln d) = 1 / (1 + d), decoded 1 / sigmoid - 1 = d = depth_init
        bias = dict(heatmap=bias_init_with_prob(0.1), depth=-math.log(self.depth_init),
                    depth_sec=-math.log(self.depth_init))
        for name, head in list(self.primary.items()) + list(self.secondary.items()):
            nn.init.constant_(head[-1].bias, bias.get(name, 0.0))

    def init_weights(self) -> None:
        super().init_weights()
        self._init_output_biases()

    # ------------------------------------------------------------------ forward
    def _key_feat(self, mlvl_feats: List[Tensor]) -> Tensor:
        """``(B, C, H, W)``: the key view (index 0) of level ``feat_level``."""
        return mlvl_feats[self.feat_level][:, 0]

    def forward_primary(self, x: Tensor) -> Dict[str, Tensor]:
        return {k: head(x) for k, head in self.primary.items()}

    def forward_secondary(self, x: Tensor, pc_map: Tensor) -> Dict[str, Tensor]:
        y = torch.cat([x, pc_map.to(x.dtype)], dim=1)
        return {k: head(y) for k, head in self.secondary.items()}

    def decode_depth(self, raw: Tensor) -> Tensor:
        return 1.0 / (raw.float().sigmoid() + self.depth_eps) - 1.0

    def decode_alpha(self, rot: Tensor) -> Tensor:
        """``(..., 4 NB)`` multibin -> ``(...)`` angle of the most confident bin."""
        r = rot.float().unflatten(-1, (self.num_bins, 4))
        conf = r[..., :2].softmax(-1)[..., 1]                        # (..., NB)
        centres = r.new_tensor(self.rot_bin_centres)
        angles = torch.atan2(r[..., 2], r[..., 3]) + centres
        best = conf.argmax(-1, keepdim=True)
        return limit_period(angles.gather(-1, best).squeeze(-1), 0.5, 2 * math.pi)

    def _geometry(self, metas: List[dict], feat: Tensor):
        in_h, in_w = input_shape_of(metas[0])
        H, W = feat.shape[-2:]
        l2i = torch.stack([key_lidar2img(m, feat.device, torch.float32) for m in metas])
        origin = torch.stack([m['radar_origin'].reshape(3) for m in metas]).to(
            device=feat.device, dtype=torch.float32)
        return dict(in_hw=(in_h, in_w), feat_hw=(H, W), stride=(in_w / W, in_h / H),
                    lidar2img=l2i, radar_origin=origin)

    def forward(self, mlvl_feats: List[Tensor], radar, metas: List[dict]) -> dict:
        """Inference: primary heads -> top-K -> association -> secondary heads.

        Returns:
            dict: the primary and secondary maps, ``dets`` (decoded top-K: ``scores``,
            ``labels`` (B, K), ``bboxes`` (B, K, 9) platform frame, bottom centre), and
            ``cls_scores`` / ``bbox_preds`` one-element lists (heatmap sigmoid, the
            regression maps stacked) for ``SRCFUAV._forward``.
        """
        x = self._key_feat(mlvl_feats)
        geo = self._geometry(metas, x)
        out = self.forward_primary(x)
        heat = out['heatmap'].float().sigmoid()
        B, ncls, H, W = heat.shape
        k = min(int(self.test_cfg.get('topk', 100)), ncls * H * W)
        hm = get_local_maximum(heat, kernel=int(self.test_cfg.get('local_maximum_kernel', 3)))
        scores, inds, labels, ys, xs = get_topk_from_heatmap(hm, k=k)
        g = {n: transpose_and_gather_feat(out[n].float(), inds)
             for n in ('offset', 'wh', 'depth', 'rot', 'dims', 'amodal')}
        sx, sy = geo['stride']
        s = g['offset'].new_tensor([sx, sy])
        ct = torch.stack([xs, ys], -1).float()
        centre2d = (ct + g['offset']) * s
        half = g['wh'].clamp(min=0) * s * 0.5
        boxes2d = torch.cat([centre2d - half, centre2d + half], -1)
        amodal_px = (ct + g['amodal']) * s
        # primary 3D boxes: the association's depth and its depth gate (their corners)
        prim = self._boxes(amodal_px, self.decode_depth(g['depth'])[..., 0],
                           self.decode_alpha(g['rot']), g['dims'],
                           g['dims'].new_zeros(B, k, 2), geo['lidar2img'])
        corners = LiDARInstance3DBoxes(prim.reshape(-1, BOX_DIM), box_dim=BOX_DIM).corners
        assoc = self.association(
            radar, geo['lidar2img'], geo['radar_origin'], boxes2d,
            self.decode_depth(g['depth'])[..., 0], corners.reshape(B, k, 8, 3),
            torch.ones_like(scores, dtype=torch.bool), geo['feat_hw'], geo['stride'])
        sec = self.forward_secondary(x, assoc['pc_map'])
        gs = {n: transpose_and_gather_feat(sec[n].float(), inds) for n in sec}
        bboxes = self._boxes(amodal_px, self.decode_depth(gs['depth_sec'])[..., 0],
                             self.decode_alpha(gs['rot_sec']), g['dims'], gs['velocity'],
                             geo['lidar2img'])
        out.update(sec)
        out['pc_map'] = assoc['pc_map']
        out['dets'] = dict(scores=scores, labels=labels, bboxes=bboxes, boxes2d=boxes2d,
                           matched=assoc['matched'])
        regs = [out[n] for n in ('offset', 'wh', 'depth', 'rot', 'dims', 'amodal')]
        regs += [sec[n] for n in self.secondary_channels]
        out['cls_scores'] = [heat]
        out['bbox_preds'] = [torch.cat([r.float() for r in regs], 1)]
        return out

    def _boxes(self, amodal_px: Tensor, depth: Tensor, alpha: Tensor, dims: Tensor,
               vel: Tensor, lidar2img: Tensor) -> Tensor:
        """``(B, K, 9)`` boxes (x, y, z_bottom, l, w, h, yaw, vx, vy) from the amodal
        centre pixels ``(B, K, 2)``, depths / alpha ``(B, K)``, dims ``(B, K, 3)``
        (l, w, h) and velocities ``(B, K, 2)``."""
        centre = unproject(amodal_px, depth, lidar2img)
        phi = view_azimuth(centre, lidar2img)
        yaw = limit_period(phi + flip_sign(lidar2img)[:, None] * alpha, 0.5, 2 * math.pi)
        bottom = centre - torch.stack([torch.zeros_like(depth), torch.zeros_like(depth),
                                       dims[..., 2] / 2], -1)
        return torch.cat([bottom, dims, yaw[..., None], vel], -1)

    # ------------------------------------------------------------------ targets
    @staticmethod
    def _gt_boxes9(gt: InstanceData, device) -> LiDARInstance3DBoxes:
        boxes = gt.bboxes_3d
        t = boxes.tensor if hasattr(boxes, 'tensor') else torch.as_tensor(boxes)
        t = t.to(device=device, dtype=torch.float32).reshape(-1, t.shape[-1])
        if t.shape[1] < BOX_DIM:   # no velocity
            t = torch.cat([t, t.new_zeros(t.shape[0], BOX_DIM - t.shape[1])], 1)
        return LiDARInstance3DBoxes(t[:, :BOX_DIM], box_dim=BOX_DIM)

    def _targets_single(self, gt_3d: InstanceData, gt_2d: Optional[InstanceData],
                        l2i: Tensor, geo: dict, device) -> dict:
        """Per-sample targets of the valid objects (``n`` of them) and the heatmap."""
        in_h, in_w = geo['in_hw']
        H, W = geo['feat_hw']
        sx, sy = geo['stride']
        boxes = self._gt_boxes9(gt_3d, device)
        labels = torch.as_tensor(gt_3d.labels_3d, device=device).long().reshape(-1)
        centre = boxes.gravity_center                                  # (n, 3)
        corners = boxes.corners                                        # (n, 8, 3)
        uv3, d3 = project_points(centre[None], l2i[None])
        uv3, d3 = uv3[0], d3[0]
        if gt_2d is not None and 'bboxes' in gt_2d and len(gt_2d.bboxes) == len(boxes):
            b = gt_2d.bboxes
            b2d = (b.tensor if hasattr(b, 'tensor') else torch.as_tensor(b)).to(
                device=device, dtype=torch.float32).reshape(-1, 4)
        else:   # the projected 3D corners, clipped to the image
            uvc, _ = project_points(corners.reshape(1, -1, 3), l2i[None])
            uvc = uvc.reshape(-1, 8, 2)
            b2d = torch.cat([uvc.amin(1), uvc.amax(1)], -1)
            b2d = torch.stack([b2d[:, 0].clamp(0, in_w), b2d[:, 1].clamp(0, in_h),
                               b2d[:, 2].clamp(0, in_w), b2d[:, 3].clamp(0, in_h)], -1)
        c2d = (b2d[:, :2] + b2d[:, 2:]) / 2
        w2d, h2d = b2d[:, 2] - b2d[:, 0], b2d[:, 3] - b2d[:, 1]
        valid = ((d3 > self.min_depth) & (w2d > 0) & (h2d > 0) & (c2d[:, 0] >= 0)
                 & (c2d[:, 0] < in_w) & (c2d[:, 1] >= 0) & (c2d[:, 1] < in_h)
                 & (labels >= 0) & (labels < self.num_classes))
        idx = torch.nonzero(valid, as_tuple=False).squeeze(1)
        s = c2d.new_tensor([sx, sy])
        ct = c2d[idx] / s
        ct_int = torch.stack([ct[:, 0].floor().clamp(0, W - 1),
                              ct[:, 1].floor().clamp(0, H - 1)], -1)
        wh = torch.stack([w2d[idx] / sx, h2d[idx] / sy], -1)
        heatmap = c2d.new_zeros(self.num_classes, H, W)
        for j in range(idx.numel()):
            radius = gaussian_radius((float(wh[j, 1]), float(wh[j, 0])),
                                     min_overlap=self.gaussian_overlap)
            gen_gaussian_target(heatmap[labels[idx[j]]],
                                [int(ct_int[j, 0]), int(ct_int[j, 1])], max(0, int(radius)))
        tens = boxes.tensor[idx]
        phi = view_azimuth(centre[idx][None], l2i[None])[0]
        alpha = limit_period(flip_sign(l2i[None])[0] * (tens[:, 6] - phi), 0.5, 2 * math.pi)
        return dict(heatmap=heatmap,
                    ind=(ct_int[:, 1] * W + ct_int[:, 0]).long(),
                    offset=ct - ct_int, wh=wh, depth=d3[idx, None], dims=tens[:, 3:6],
                    amodal=uv3[idx] / s - ct_int, velocity=tens[:, 7:9], alpha=alpha,
                    boxes2d=b2d[idx], corners=corners[idx])

    @staticmethod
    def _pad(items: List[Tensor], M: int) -> Tensor:
        """Stack per-sample ``(n_b, ...)`` into ``(B, M, ...)`` with zeros."""
        out = items[0].new_zeros((len(items), M) + tuple(items[0].shape[1:]))
        for b, t in enumerate(items):
            out[b, :t.shape[0]] = t
        return out

    def get_targets(self, gt_3d: List[InstanceData], gt_2d, geo: dict, device) -> dict:
        gts_2d = gt_2d if gt_2d is not None else [None] * len(gt_3d)
        per = [self._targets_single(g3, g2, geo['lidar2img'][b], geo, device)
               for b, (g3, g2) in enumerate(zip(gt_3d, gts_2d))]
        counts = [p['ind'].numel() for p in per]
        M = max(1, max(counts))
        tg = {k: self._pad([p[k] for p in per], M) for k in per[0] if k != 'heatmap'}
        tg['heatmap'] = torch.stack([p['heatmap'] for p in per])
        tg['mask'] = torch.arange(M, device=device)[None] < torch.tensor(
            counts, device=device)[:, None]
        return tg

    # ------------------------------------------------------------------ loss
    def loss(self, mlvl_feats: List[Tensor], radar, metas: List[dict],
             batch_gt_instances_3d: List[InstanceData],
             batch_gt_instances: Optional[List[InstanceData]] = None) -> Dict[str, Tensor]:
        """Primary heads, GT association, secondary heads and the CenterFusion losses
        (fp32, also under bf16 autocast)."""
        x = self._key_feat(mlvl_feats)
        geo = self._geometry(metas, x)
        out = self.forward_primary(x)
        with torch.no_grad():
            tg = self.get_targets(batch_gt_instances_3d, batch_gt_instances, geo, x.device)
            assoc = self.association(radar, geo['lidar2img'], geo['radar_origin'],
                                     tg['boxes2d'], tg['depth'][..., 0], tg['corners'],
                                     tg['mask'], geo['feat_hw'], geo['stride'])
        out.update(self.forward_secondary(x, assoc['pc_map']))
        with torch.autocast(x.device.type, enabled=False):
            losses = self._losses({k: v.float() for k, v in out.items()}, tg)
        SRCFUAVHead._check_finite(losses, metas)   # the same NaN guard as the main head
        return losses

    def _multibin_loss(self, rot: Tensor, alpha: Tensor, mask: Tensor, num: float) -> Tensor:
        """CenterNet's multibin: per bin, cross-entropy of in / out and smooth L1 of
        (sin, cos) of the residual to the bin centre for the objects inside it.
        ``rot (B, M, 4 NB)``, ``alpha (B, M)``, ``mask (B, M)``."""
        r = rot.unflatten(-1, (self.num_bins, 4))[mask]               # (P, NB, 4)
        a = alpha[mask]
        loss = rot.sum() * 0.0
        if a.numel() == 0:
            return loss
        for k, c in enumerate(self.rot_bin_centres):
            res = limit_period(a - c, 0.5, 2 * math.pi)
            inside = res.abs() < self.rot_bin_half_width
            loss = loss + F.cross_entropy(r[:, k, :2], inside.long(), reduction='sum') / num
            if inside.any():
                loss = loss + (F.smooth_l1_loss(r[inside, k, 2], torch.sin(res[inside]),
                                                reduction='mean')
                               + F.smooth_l1_loss(r[inside, k, 3], torch.cos(res[inside]),
                                                  reduction='mean'))
        return loss * self.loss_rot_weight

    def _losses(self, out: Dict[str, Tensor], tg: dict) -> Dict[str, Tensor]:
        mask = tg['mask']
        num = max(float(mask.sum()), 1.0)
        hm = out['heatmap'].sigmoid().clamp(1e-4, 1 - 1e-4)   # CenterNet's _sigmoid
        losses = dict(loss_heatmap=self.loss_heatmap(hm, tg['heatmap'], avg_factor=num))
        g = {k: transpose_and_gather_feat(out[k], tg['ind'])
             for k in ('offset', 'wh', 'depth', 'rot', 'dims', 'amodal', 'depth_sec',
                       'rot_sec', 'velocity')}

        def l1(loss_fn, pred, target):
            w = mask[..., None].expand_as(pred).float()
            return loss_fn(pred, target, w, avg_factor=num * pred.shape[-1])

        losses['loss_offset'] = l1(self.loss_offset, g['offset'], tg['offset'])
        losses['loss_wh'] = l1(self.loss_wh, g['wh'], tg['wh'])
        losses['loss_depth'] = l1(self.loss_depth, self.decode_depth(g['depth']), tg['depth'])
        losses['loss_dims'] = l1(self.loss_dims, g['dims'], tg['dims'])
        losses['loss_amodal'] = l1(self.loss_amodal, g['amodal'], tg['amodal'])
        losses['loss_rot'] = self._multibin_loss(g['rot'], tg['alpha'], mask, num)
        losses['loss_depth_sec'] = l1(self.loss_depth, self.decode_depth(g['depth_sec']),
                                      tg['depth'])
        losses['loss_rot_sec'] = self._multibin_loss(g['rot_sec'], tg['alpha'], mask, num)
        losses['loss_velocity'] = l1(self.loss_velocity, g['velocity'], tg['velocity'])
        return losses

    # ------------------------------------------------------------------ predict
    def predict(self, mlvl_feats: List[Tensor], radar, metas: List[dict]
                ) -> List[InstanceData]:
        return self.predict_by_feat(self(mlvl_feats, radar, metas), metas)

    def predict_by_feat(self, out: dict, metas: List[dict]) -> List[InstanceData]:
        """Top-K detections -> score threshold -> optional circle NMS -> ``max_num``."""
        dets = out['dets']
        thr = self.test_cfg.get('score_threshold')
        radius = self.test_cfg.get('circle_nms_radius')
        max_num = int(self.test_cfg.get('max_num', dets['scores'].shape[1]))
        results = []
        for b, meta in enumerate(metas):
            scores, labels = dets['scores'][b].float(), dets['labels'][b].long()
            boxes = dets['bboxes'][b].float()
            keep = torch.ones_like(scores, dtype=torch.bool) if thr is None else scores > thr
            scores, labels, boxes = scores[keep], labels[keep], boxes[keep]
            if radius is not None and scores.numel() > 1:
                kept = []
                for c in labels.unique():
                    idx = torch.nonzero(labels == c, as_tuple=False).squeeze(1)
                    d = torch.cat([boxes[idx, :2], scores[idx, None]], 1).detach().cpu()
                    # mmdet3d's circle_nms compares squared BEV distances
                    k = circle_nms(d.numpy(), float(radius) ** 2, post_max_size=idx.numel())
                    kept.append(idx[torch.as_tensor(k, dtype=torch.long,
                                                    device=idx.device)])
                kept = torch.cat(kept)
                kept = kept[scores[kept].argsort(descending=True)]
                scores, labels, boxes = scores[kept], labels[kept], boxes[kept]
            order = scores.argsort(descending=True)[:max_num]
            box_type = meta.get('box_type_3d') or LiDARInstance3DBoxes
            res = InstanceData()
            res.bboxes_3d = box_type(boxes[order], box_dim=BOX_DIM)
            res.scores_3d = scores[order]
            res.labels_3d = labels[order]
            results.append(res)
        return results
