"""BEVFormer head (image-only baseline, ``shared/reference/baselines.md`` section 1) on
``SRCFUAVHead``'s losses, matching and decoding.

Symbols: ``B`` batch, ``V`` images per sample (= ``T`` frames x ``N`` cameras, key frame
first, then older), ``Q_bev`` BEV queries, ``C`` embed dims, ``L`` image levels.

forward (the only override besides ``__init__``)::

    prev_bev = None
    with no_grad, encoder in eval mode:                 # BEVFormer's obtain_history_bev
        for frame t = T-1 (oldest) .. 1:
            prev_bev = encoder(feats of t, lidar2img of t, prev_bev)
    bev = encoder(feats of the key frame, its lidar2img, prev_bev)    # with gradients
    cls_scores, bbox_preds = decoder(bev)               # per layer, query space

and returns the dict ``SRCFUAVHead.loss_by_feat`` / ``predict_by_feat`` read, with
``init = dict(proposal=None)``: there is no proposal network, so no 2D loss. The history
is BEVFormer's recurrent previous BEV (each frame's BEV is built with the one before as
its TSA history), not the stacked frames of SparseBEV / SRCF-UAV.
"""
from typing import List, Optional

import torch
from mmdet3d.registry import MODELS
from torch import Tensor

from .srcf_uav_decoder import decoder_geometry
from .srcf_uav_head import SRCFUAVHead

__all__ = ['BEVFormerHead']


@MODELS.register_module()
class BEVFormerHead(SRCFUAVHead):
    """BEV encoder + detection decoder; every loss / decoding argument as ``SRCFUAVHead``.

    Args:
        encoder (dict): ``BEVFormerEncoder`` config.
        decoder (dict): ``BEVFormerDecoder`` config.
        num_frames (int, optional): frames used (key + history, newest history first);
            None = all frames of the input (the pipeline's ``num_frames``).
        **kwargs: ``SRCFUAVHead`` arguments (``num_classes``, ``pc_range``, losses,
            ``code_weights``, ``bbox_coder``, ``train_cfg``, ``test_cfg``, ...);
            ``query_init`` must be None.
    """

    def __init__(self, encoder: dict, decoder: dict, num_frames: Optional[int] = None,
                 query_init: Optional[dict] = None, **kwargs) -> None:
        assert query_init is None, 'BEVFormer makes its own queries (query_init=None)'
        super().__init__(query_init=None, decoder=decoder, **kwargs)
        self.encoder = MODELS.build(encoder)
        assert self.encoder.pc_range == self.pc_range, \
            'the BEV grid must cover the head pc_range (the decoder samples it at the ' \
            'normalised query centres)'
        assert num_frames is None or num_frames >= 1, num_frames
        self.num_frames = num_frames

    supports_denoising = False   # the deformable DETR decoder takes no query mask

    def forward(self, mlvl_feats: List[Tensor], radar, metas: List[dict]) -> dict:
        """Args:
            mlvl_feats (list[Tensor]): per level ``(B, V, C, H_l, W_l)``.
            radar: ignored (image only).
            metas (list[dict]): per sample, ``lidar2img (V, 4, 4)``, the input shape and
                ``num_cams`` (N, default 1).

        Returns:
            dict: ``cls_scores`` / ``bbox_preds`` per-layer lists, ``bev (B, Q_bev, C)``
            and ``init`` (``proposal=None``).
        """
        B, V = mlvl_feats[0].shape[:2]
        geometry = decoder_geometry(metas, mlvl_feats[0].device)
        lidar2img, input_hw = geometry['lidar2img'], geometry['pad_shape']
        num_cams = int(metas[0].get('num_cams') or 1)
        assert V % num_cams == 0, f'{V} images are not frames x {num_cams} cameras'
        num_frames = V // num_cams
        if self.num_frames is not None:
            num_frames = min(num_frames, self.num_frames)

        def frame(t):
            views = slice(t * num_cams, (t + 1) * num_cams)
            return [f[:, views] for f in mlvl_feats], lidar2img[:, views]

        prev_bev = None
        if num_frames > 1:
            was_training = self.encoder.training
            self.encoder.eval()                # no dropout for the history (as BEVFormer)
            with torch.no_grad():
                for t in range(num_frames - 1, 0, -1):                # oldest -> newest
                    feats, l2i = frame(t)
                    prev_bev = self.encoder(feats, l2i, input_hw, prev_bev)
            self.encoder.train(was_training)
        feats, l2i = frame(0)
        bev = self.encoder(feats, l2i, input_hw, prev_bev)
        cls_scores, bbox_preds = self.decoder(bev, (self.encoder.bev_h, self.encoder.bev_w))
        return dict(cls_scores=cls_scores, bbox_preds=bbox_preds, bev=bev,
                    init=dict(proposal=None))
