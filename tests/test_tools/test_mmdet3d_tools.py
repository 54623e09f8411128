"""mmdet3d's own tools, run through ``mim run mmdet3d`` on our configs and logs."""
import json
import os
import os.path as osp
import subprocess
import sys

import pytest

REPO = osp.dirname(osp.dirname(osp.dirname(osp.abspath(__file__))))
MIM = osp.join(osp.dirname(sys.executable), 'mim')
CPU_CONFIG = 'configs/srcf_uav/srcf-uav-cpu_r18_4f_192x512_1e_uav.py'
pytestmark = pytest.mark.skipif(not osp.exists(MIM), reason='mim is not beside this python')


def _mim_run(*args, cwd=REPO):
    env = dict(os.environ, OMP_NUM_THREADS='1', MPLBACKEND='Agg')
    proc = subprocess.run([MIM, 'run', 'mmdet3d', *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, (proc.stdout + proc.stderr)[-3000:]
    return proc.stdout


def test_print_config_resolves_our_modules():
    out = _mim_run('print_config', CPU_CONFIG)
    assert "type='SRCFUAV')" in out and "type='UAVHungarianAssigner3D')" in out
    assert "'srcf_uav'," in out.split('custom_imports', 1)[1][:120]


def test_analyze_logs_on_a_training_scalars_json(tmp_path):
    # the lines mmengine's LocalVisBackend writes to vis_data/scalars.json
    log = tmp_path / 'scalars.json'
    with open(log, 'w') as f:
        for it in range(1, 9):
            f.write(json.dumps(dict(lr=1e-3, loss=10.0 / it, loss_bbox=5.0 / it,
                                    time=0.7, epoch=1, iter=it, step=it)) + '\n')
        f.write(json.dumps({'UAV/mAP': 0.1, 'step': 1}) + '\n')
    png = tmp_path / 'loss.png'
    _mim_run('analyze_logs', 'plot_curve', str(log), '--keys', 'loss', 'loss_bbox',
             '--out', str(png))
    assert png.is_file() and png.stat().st_size > 1000
    out = _mim_run('analyze_logs', 'cal_train_time', str(log))
    assert 'average iter time: 0.7000 s/iter' in out


def test_browse_dataset_on_our_dataset(tmp_path):
    sys.path.insert(0, osp.join(REPO, 'tests', 'test_datasets'))
    from _info_factory import make_fake_data_root
    make_fake_data_root(tmp_path / 'data', num_samples=2, split='train')
    out = tmp_path / 'browse'
    _mim_run('browse_dataset', CPU_CONFIG, '--not-show', '--output-dir', str(out), '--task',
             'mono_det', '--cfg-options', f'train_dataloader.dataset.data_root={tmp_path}/data/')
    assert sorted(p.name for p in out.iterdir()) == ['0.jpg', '1.jpg']
