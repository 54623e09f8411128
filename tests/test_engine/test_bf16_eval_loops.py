"""UAVValLoop / UAVTestLoop: fp16=True stays on where autocast is native and falls back to
fp32, with a warning, on a CPU that would emulate bf16."""
from types import SimpleNamespace

import pytest
import torch
from mmengine.evaluator import Evaluator
from torch.utils.data import DataLoader

from srcf_uav.engine import bf16_eval_loops
from srcf_uav.engine.bf16_eval_loops import UAVTestLoop, UAVValLoop


def _runner():
    return SimpleNamespace(visualizer=SimpleNamespace(dataset_meta=None))


@pytest.mark.parametrize('loop_cls', [UAVValLoop, UAVTestLoop])
@pytest.mark.parametrize('native', [True, False])
def test_fp16_falls_back_only_without_native_units(monkeypatch, loop_cls, native):
    monkeypatch.setattr(bf16_eval_loops, 'cpu_has_bf16', lambda: native)
    monkeypatch.setattr(torch.cuda, 'is_available', lambda: False)
    logged = []
    monkeypatch.setattr(bf16_eval_loops, 'print_log', lambda msg, **kw: logged.append(msg))
    loader = DataLoader([0, 1])
    loop = loop_cls(_runner(), loader, Evaluator([]), fp16=True)
    assert loop.fp16 is native
    assert len(logged) == (0 if native else 1)
    assert native or (loop_cls.__name__ in logged[0] and 'running fp32' in logged[0])
    assert loop_cls(_runner(), loader, Evaluator([]), fp16=False).fp16 is False


def test_a_gpu_keeps_fp16(monkeypatch):
    monkeypatch.setattr(bf16_eval_loops, 'cpu_has_bf16', lambda: False)
    monkeypatch.setattr(torch.cuda, 'is_available', lambda: True)
    assert UAVTestLoop(_runner(), DataLoader([0]), Evaluator([]), fp16=True).fp16 is True


def test_the_configs_use_them():
    from mmengine.config import Config
    cfg = Config.fromfile('configs/srcf_uav/srcf-uav-cpu_r18_4f_192x512_1e_uav.py')
    assert cfg.val_cfg.type == 'UAVValLoop' and cfg.test_cfg.type == 'UAVTestLoop'
