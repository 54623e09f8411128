"""`mim test` runs UAVMetric on a checkpoint (the CPU config, a fake test split)."""
import json
import os
import os.path as osp
import subprocess
import sys

import pytest
import torch

REPO = osp.dirname(osp.dirname(osp.dirname(osp.abspath(__file__))))
sys.path.insert(0, osp.join(REPO, 'tests', 'test_datasets'))
from _info_factory import make_fake_data_root  # noqa: E402
CPU_CONFIG = osp.join(REPO, 'configs', 'srcf_uav', 'srcf-uav-cpu_r18_4f_192x512_1e_uav.py')
MIM = osp.join(osp.dirname(sys.executable), 'mim')


@pytest.mark.skipif(not osp.exists(MIM), reason='mim is not installed beside this python')
def test_mim_test_prints_table_i_and_writes_json(tmp_path):
    from mmengine.config import Config
    from mmengine.registry import init_default_scope
    from mmdet3d.registry import MODELS
    import srcf_uav.models  # noqa: F401
    make_fake_data_root(tmp_path / 'data', num_samples=3, split='test')
    init_default_scope('mmdet3d')
    cfg = Config.fromfile(CPU_CONFIG)
    torch.manual_seed(0)
    model = MODELS.build(cfg.model)
    ckpt = tmp_path / 'model.pth'
    torch.save({'state_dict': model.state_dict(), 'meta': {}}, ckpt)
    work = tmp_path / 'work'
    env = dict(os.environ, OMP_NUM_THREADS='1', MPLBACKEND='Agg')
    cmd = [MIM, 'test', 'mmdet3d', CPU_CONFIG, '--checkpoint', str(ckpt), '--launcher', 'none',
           '--work-dir', str(work), '--cfg-options',
           f'test_dataloader.dataset.data_root={tmp_path}/data/',
           'test_dataloader.num_workers=0', 'default_hooks.visualization.draw=False']
    proc = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True, timeout=300)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out[-3000:]
    assert 'SRCF-UAV-cpu' in out and 'mAP(%)' in out and 'AHE' in out
    reports = [osp.join(d, f) for d, _, fs in os.walk(work) for f in fs
               if f == 'uav_metric.json']
    assert len(reports) == 1, reports
    report = json.load(open(reports[0]))
    assert report['overall']['num_samples'] == 3
    assert report['overall']['num_gt'] == 3
    # the conditions reach the metric through the pipeline's meta_keys
    assert set(report['breakdown']['drone_model']) == {'mavic3e'}
    assert 'unknown' not in report['breakdown']['lighting']
    assert 'unknown' not in report['breakdown']['scene']
