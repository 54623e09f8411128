"""ONNX export of ``SRCFUAV`` (the PyTorch sampling path) and decoding of its outputs.

``SRCFUAV.predict`` reads the camera matrices, stamps and radar points from per-sample
metainfo and Python lists; a traced graph would freeze every value that passes through
numpy or a Python list. ``SRCFUAVExportModule`` wraps a built detector in a forward over
tensors only (batch 1)::

    imgs          (1, V, 3, H, W)  normalised network input (the data preprocessor's)
    lidar2img     (1, V, 4, 4)     after the test augmentation, key frame first
    time_diff     (1, V)           t_key - t_v, seconds
    radar_origin  (1, 3)           radar position in the platform frame
    radar_points  (1, N, D)        padded to a fixed N (the export's), D = radar_in_channels
    num_radar     (1,) int64       how many rows of radar_points are real (<= N)
    -> cls_scores (1, Q, num_classes), bbox_preds (1, Q, 10): the last decoder layer
       (+ proposal_heatmap (1, K, H', W'), proposal_offset (1, 2, H', W') when the head's
       ``test_cfg.ray_refine`` needs them on the host: ``output_names``)

V, H, W, N are fixed by the example input; the static metainfo (image shape, cameras
per frame) is fixed at construction. Radar rows past ``num_radar`` are masked as the
detector's own batch padding is (zero features, masked), so one graph takes any count up
to N. ``decode_outputs`` turns the outputs into ``SRCFUAV.predict``'s detections with the
head's own ``predict_by_feat`` (coder, score threshold, circle NMS run outside the graph:
their data-dependent loops do not export). ``tools/export_onnx.py`` is the command line.
"""
from typing import List, Optional, Sequence, Tuple

import numpy as np
import torch
from mmengine.structures import InstanceData
from torch import Tensor, nn

INPUT_NAMES = ('imgs', 'lidar2img', 'time_diff', 'radar_origin', 'radar_points', 'num_radar')
OUTPUT_NAMES = ('cls_scores', 'bbox_preds')
PROPOSAL_OUTPUT_NAMES = ('proposal_heatmap', 'proposal_offset')   # for HeatmapRayRefiner
# the metainfo that stays fixed in the graph (shapes and camera layout)
STATIC_META_KEYS = ('img_shape', 'pad_shape', 'batch_input_shape', 'num_views', 'num_frames',
                    'num_cams')
DEFAULT_OPSET = 17           # GridSample needs >= 16


class SRCFUAVExportModule(nn.Module):
    """Tensor-only forward of a built ``SRCFUAV`` (module docstring).

    Args:
        model: an ``SRCFUAV`` in eval mode.
        static_meta (dict): ``STATIC_META_KEYS`` of the samples the graph will take.
    """

    def __init__(self, model: nn.Module, static_meta: dict) -> None:
        super().__init__()
        self.model = model
        self.static_meta = {k: static_meta[k] for k in STATIC_META_KEYS if k in static_meta}
        self.with_proposal = getattr(model.pts_bbox_head, 'ray_refiner', None) is not None

    @property
    def output_names(self) -> Tuple[str, ...]:
        """The graph's outputs: ``OUTPUT_NAMES`` (+ ``PROPOSAL_OUTPUT_NAMES``)."""
        return OUTPUT_NAMES + (PROPOSAL_OUTPUT_NAMES if self.with_proposal else ())

    def metas(self, lidar2img: Tensor, time_diff: Tensor, radar_origin: Tensor) -> List[dict]:
        return [dict(self.static_meta, lidar2img=lidar2img[0], time_diff=time_diff[0],
                     radar_origin=radar_origin[0])]

    def radar(self, radar_points: Tensor, num_radar: Tensor):
        """The encoder on all N rows, then the rows past ``num_radar`` masked and zeroed as
        ``RadarMLPEncoder`` pads a batch; None for an image-only model."""
        model = self.model
        if model.radar_encoder is None:
            return None
        rf = model.radar_encoder([radar_points[0]])
        N = radar_points.shape[1]
        mask = torch.arange(N, device=radar_points.device)[None] < num_radar[:, None]
        keep = mask.to(rf.feats.dtype)
        return rf.replace(feats=rf.feats * keep[..., None], xyz=rf.xyz * keep[..., None],
                          vr=rf.vr * keep, conf=rf.conf * keep, mask=mask)

    def forward(self, imgs: Tensor, lidar2img: Tensor, time_diff: Tensor,
                radar_origin: Tensor, radar_points: Tensor, num_radar: Tensor
                ) -> Tuple[Tensor, ...]:
        model = self.model
        metas = self.metas(lidar2img, time_diff, radar_origin)
        num_cams = int(self.static_meta.get('num_cams') or model.num_cams)
        feats = model.extract_img_feat(imgs, num_cams, use_cache=False)
        out = model.pts_bbox_head(feats, self.radar(radar_points, num_radar), metas)
        outputs = (out['cls_scores'][-1], out['bbox_preds'][-1])
        if self.with_proposal:
            proposal = out['init']['proposal']
            outputs += (proposal['heatmap'], proposal['offset'])
        return outputs


def export_inputs(batch_inputs: dict, meta: dict, max_radar: int,
                  radar_channels: int) -> Tuple[Tuple[Tensor, ...], dict]:
    """The export module's inputs for one preprocessed sample.

    Args:
        batch_inputs (dict): the data preprocessor's ``inputs`` (``imgs (1, V, 3, H, W)``,
            ``points`` a list of one ``(N_r, D)`` tensor or absent).
        meta (dict): the sample's metainfo after ``SRCFUAV._build_metas`` (``lidar2img``,
            ``time_diff``, ``radar_origin`` tensors).
        max_radar (int): N, the padded radar rows of the graph.
        radar_channels (int): D.

    Returns:
        the input tuple (``INPUT_NAMES`` order) and the static metainfo.
    """
    imgs = batch_inputs['imgs']
    device = imgs.device
    points = (batch_inputs.get('points') or [torch.zeros(0, radar_channels)])[0]
    points = torch.as_tensor(points, dtype=torch.float32, device=device)
    if points.shape[0] > max_radar:
        raise ValueError(f'radar_points: the sample has {points.shape[0]} radar points, the '
                         f'graph takes at most max_radar={max_radar}')
    padded = points.new_zeros(1, max_radar, radar_channels)
    padded[0, :points.shape[0]] = points
    inputs = (imgs, meta['lidar2img'][None].float(), meta['time_diff'][None].float(),
              meta['radar_origin'][None].float(), padded,
              torch.tensor([points.shape[0]], dtype=torch.long, device=device))
    return inputs, {k: meta[k] for k in STATIC_META_KEYS if k in meta}


def export_onnx(module: SRCFUAVExportModule, inputs: Sequence[Tensor], path: str,
                opset: int = DEFAULT_OPSET) -> str:
    """Trace ``module`` on ``inputs`` and write the ONNX graph to ``path`` (TorchScript
    exporter: the tracing one, which takes the sampling's ``grid_sample``)."""
    module.eval()
    with torch.no_grad():
        torch.onnx.export(module, tuple(inputs), path, dynamo=False, opset_version=opset,
                          input_names=list(INPUT_NAMES),
                          output_names=list(module.output_names))
    return path


def run_onnxruntime(path: str, inputs: Sequence[Tensor],
                    session: Optional[object] = None) -> Tuple[np.ndarray, ...]:
    """The graph's outputs (``SRCFUAVExportModule.output_names``, in that order) from
    onnxruntime (CPU) for the export's inputs."""
    import onnxruntime as ort
    sess = session or ort.InferenceSession(path, providers=['CPUExecutionProvider'])
    feed = {name: t.detach().cpu().numpy() for name, t in zip(INPUT_NAMES, inputs)}
    return tuple(sess.run([o.name for o in sess.get_outputs()], feed))


def decode_outputs(model: nn.Module, outputs: Sequence, metas: List[dict]
                   ) -> List[InstanceData]:
    """The detector's detections from the graph's ``outputs`` (``cls_scores, bbox_preds``
    and, with a ray refiner, the proposal heatmap and offsets) by ``predict_by_feat``."""
    tensors = [torch.as_tensor(np.asarray(x)) for x in outputs]
    out = dict(cls_scores=[tensors[0]], bbox_preds=[tensors[1]])
    if len(tensors) == len(OUTPUT_NAMES) + len(PROPOSAL_OUTPUT_NAMES):
        out['init'] = dict(proposal=dict(zip(('heatmap', 'offset'), tensors[2:])))
    return model.pts_bbox_head.predict_by_feat(out, metas)
