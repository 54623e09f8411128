"""UAVBf16OptimWrapper: the forward under bf16 autocast on the CPU, the fp32 fallback where
bf16 is not native, and (slow) a detector that learns its boxes in bf16."""
import sys
from pathlib import Path

import pytest
import torch
from mmdet3d.registry import OPTIM_WRAPPERS

from srcf_uav.engine import UAVBf16OptimWrapper, bf16_optim_wrapper, cpu_has_bf16

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'test_models'))
from _detector_factory import (build_model, make_batch, small_model_cfg,  # noqa: E402
                               top_box_errors, train_steps)
from test_srcf_uav_detector import _no_dropout  # noqa: E402

needs_bf16 = pytest.mark.skipif(not cpu_has_bf16(), reason='no native bf16 on this CPU')


class _Probe(torch.nn.Module):
    def __init__(self):
        super().__init__()
        self.fc = torch.nn.Linear(4, 4)

    def forward(self, x):
        return self.fc(x)


def _wrapper(model, **kw):
    return OPTIM_WRAPPERS.build(dict(type='UAVBf16OptimWrapper', optimizer=torch.optim.SGD(
        model.parameters(), lr=0.1), **kw))


@needs_bf16
def test_forward_runs_in_bf16_inside_the_context_only():
    model = _Probe()
    wrapper = _wrapper(model)
    assert isinstance(wrapper, UAVBf16OptimWrapper)
    with wrapper.optim_context(model):
        assert model(torch.ones(2, 4)).dtype == torch.bfloat16
    assert model(torch.ones(2, 4)).dtype == torch.float32


def test_falls_back_to_fp32_or_raises_without_bf16(monkeypatch):
    monkeypatch.setattr(bf16_optim_wrapper, 'cpu_has_bf16', lambda: False)
    model = _Probe()
    with _wrapper(model).optim_context(model):
        assert model(torch.ones(2, 4)).dtype == torch.float32
    with pytest.raises(RuntimeError, match='bf16 autocast is not native'):
        with _wrapper(model, fallback='error').optim_context(model):
            pass


@pytest.mark.slow
@needs_bf16
def test_detector_learns_to_place_boxes_in_bf16():
    """The default run's learning check (test_learns_to_place_boxes: seed 0, top box of
    each sample within 1 m of its GT) with every forward under the wrapper's bf16
    autocast. bf16 takes another path: after fp32's 60 steps its boxes are still 8 / 25 m
    off (as another seed would be), after 120 steps 0.15 / 0.16 m (measured with the
    earlier BatchNorm CPU config, where fp32 needed 60; the GroupNorm config passes too)."""
    model = build_model(_no_dropout(small_model_cfg()), seed=0)
    model.pts_bbox_head.bbox_coder.score_threshold = None
    inputs, samples = make_batch(seed=1, h=32, w=96, empty_radar=())
    wrapper = _wrapper(model)
    hist = train_steps(model, inputs, samples, steps=120, lr=1e-3, decay_at=0.6,
                       context=wrapper.optim_context)
    errs = top_box_errors(model, inputs, samples)
    assert max(errs) < 1.0, errs
    assert min(hist[-5:]) < 0.3 * hist[0], hist
