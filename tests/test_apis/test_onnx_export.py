"""ONNX export: onnxruntime's detections equal ``SRCFUAV.predict``'s on other inputs too."""
import os.path as osp
import sys

import numpy as np
import pytest
import torch

sys.path.insert(0, osp.join(osp.dirname(__file__), '..', 'test_models'))
from _detector_factory import build_model, make_batch, small_model_cfg  # noqa: E402

from srcf_uav.apis.onnx_export import (INPUT_NAMES, OUTPUT_NAMES,  # noqa: E402
                                       PROPOSAL_OUTPUT_NAMES, SRCFUAVExportModule,
                                       decode_outputs, export_inputs, export_onnx,
                                       run_onnxruntime)

pytest.importorskip('onnxruntime')
MAX_RADAR = 16
RADAR_CHANNELS = 5


def _sample(model, seed, num_radar):
    inputs, samples = make_batch(seed=seed, num_samples=1, empty_radar=())
    inputs['points'] = [inputs['points'][0][:num_radar]]
    metas = model._build_metas(samples, inputs['imgs'])
    return inputs, samples, metas


def _assert_same_detections(ours, ref):
    assert len(ours.scores_3d) == len(ref.scores_3d) > 0
    torch.testing.assert_close(ours.scores_3d, ref.scores_3d, atol=1e-4, rtol=1e-4)
    torch.testing.assert_close(ours.bboxes_3d.tensor, ref.bboxes_3d.tensor, atol=1e-3,
                               rtol=1e-4)


@pytest.fixture(scope='module')
def exported(tmp_path_factory):
    model = build_model(small_model_cfg()).eval()
    # random weights score ~ the 0.01 class prior: keep every box, the circle NMS too
    model.pts_bbox_head.bbox_coder.score_threshold = 0.0
    inputs, _, metas = _sample(model, seed=0, num_radar=8)
    args, static = export_inputs(inputs, metas[0], MAX_RADAR, RADAR_CHANNELS)
    module = SRCFUAVExportModule(model, static).eval()
    path = export_onnx(module, args, str(tmp_path_factory.mktemp('onnx') / 'srcf_uav.onnx'))
    return model, module, path


def test_graph_takes_every_input_and_matches_pytorch(exported):
    import onnx
    model, module, path = exported
    graph = onnx.load(path).graph
    assert [i.name for i in graph.input] == list(INPUT_NAMES)   # none folded into constants
    # the host-side ray refiner (the CPU config's test_cfg.ray_refine) needs the heatmap
    refine = model.pts_bbox_head.ray_refiner is not None
    assert [o.name for o in graph.output] == list(
        OUTPUT_NAMES + (PROPOSAL_OUTPUT_NAMES if refine else ()))
    inputs, _, metas = _sample(model, seed=0, num_radar=8)
    args, _ = export_inputs(inputs, metas[0], MAX_RADAR, RADAR_CHANNELS)
    with torch.no_grad():
        ref = module(*args)
    for ours, want in zip(run_onnxruntime(path, args), ref):
        np.testing.assert_allclose(ours, want.numpy(), atol=1e-4, rtol=1e-4)


@pytest.mark.parametrize('seed,num_radar', [(0, 8), (3, 3), (5, 0)])
def test_onnxruntime_detections_equal_predict(exported, seed, num_radar):
    """Other images, cameras, stamps and radar counts through the one graph (padded to
    MAX_RADAR rows) give ``model.predict``'s detections on the unpadded sample."""
    model, _, path = exported
    inputs, samples, metas = _sample(model, seed, num_radar)
    moved = metas[0]['lidar2img'].clone()
    moved[:, 0, 3] += 3.0 * seed                      # a camera shifted sideways
    for s in samples:
        s.set_metainfo(dict(lidar2img=list(moved.numpy().astype(np.float64))))
    metas = model._build_metas(samples, inputs['imgs'])
    args, _ = export_inputs(inputs, metas[0], MAX_RADAR, RADAR_CHANNELS)
    outs = run_onnxruntime(path, args)
    with torch.no_grad():
        ref = model.predict(inputs, samples)[0].pred_instances_3d
    _assert_same_detections(decode_outputs(model, outs, metas)[0], ref)


def test_too_many_radar_points_is_a_clear_error(exported):
    model, _, _ = exported
    inputs, _, metas = _sample(model, seed=0, num_radar=8)
    inputs['points'] = [torch.zeros(MAX_RADAR + 1, RADAR_CHANNELS)]
    with pytest.raises(ValueError, match='radar_points: the sample has 17 radar points'):
        export_inputs(inputs, metas[0], MAX_RADAR, RADAR_CHANNELS)
