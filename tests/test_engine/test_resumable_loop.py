"""UAVEpochBasedTrainLoop: per-batch seeds, and (slow) a training killed with SIGKILL
mid-epoch and resumed with ``--resume`` ends with the same weights and losses as an
uninterrupted one of the same seed."""
import json
import os
import os.path as osp
import signal
import subprocess
import sys
import time

import pytest
import torch

import srcf_uav  # noqa: F401
from srcf_uav.engine import batch_seed

REPO = osp.dirname(osp.dirname(osp.dirname(osp.abspath(__file__))))
MIM = osp.join(osp.dirname(sys.executable), 'mim')
CPU_CONFIG = 'configs/srcf_uav/srcf-uav-cpu_r18_4f_192x512_1e_uav.py'
sys.path.insert(0, osp.join(REPO, 'tests', 'test_datasets'))
from _info_factory import make_fake_data_root  # noqa: E402

NUM_SAMPLES, CKPT_EVERY = 6, 2           # batch 1: 6 iterations, checkpoints at 2, 4, 6


def test_batch_seeds_depend_on_seed_epoch_and_index():
    seeds = {batch_seed(s, e, i) for s in (0, 1) for e in (0, 1) for i in range(5)}
    assert len(seeds) == 20
    assert batch_seed(0, 1, 3) == batch_seed(0, 1, 3)


def _cmd(data_root, work, *extra):
    return [MIM, 'train', 'mmdet3d', CPU_CONFIG, '--launcher', 'none', '--work-dir', str(work),
            *extra, '--cfg-options', f'train_dataloader.dataset.data_root={data_root}/',
            f'val_dataloader.dataset.data_root={data_root}/',
            'val_dataloader.dataset.ann_file=uav_infos_train.pkl',
            'train_dataloader.batch_size=1', 'default_hooks.logger.interval=1',
            'default_hooks.checkpoint.by_epoch=False',
            f'default_hooks.checkpoint.interval={CKPT_EVERY}',
            'default_hooks.checkpoint.max_keep_ckpts=10', 'randomness.deterministic=True']


def _env():
    return dict(os.environ, OMP_NUM_THREADS='1', MPLBACKEND='Agg')


def _losses(work):
    """iteration -> total loss, from the run's scalars.json (every vis_data folder)."""
    out = {}
    for d, _, files in os.walk(work):
        if 'scalars.json' in files:
            for line in open(osp.join(d, 'scalars.json')):
                row = json.loads(line)
                if 'loss' in row:
                    out[row['step']] = row['loss']
    return out


def _weights(path):
    return torch.load(path, map_location='cpu', weights_only=False)['state_dict']


@pytest.mark.slow
@pytest.mark.skipif(not osp.exists(MIM), reason='mim is not beside this python')
def test_sigkill_mid_epoch_then_resume_matches_uninterrupted(tmp_path):
    data = tmp_path / 'data'
    make_fake_data_root(data, num_samples=NUM_SAMPLES, split='train')
    ref = tmp_path / 'ref'
    proc = subprocess.run(_cmd(data, ref), cwd=REPO, env=_env(), capture_output=True,
                          text=True, timeout=600)
    assert proc.returncode == 0, (proc.stdout + proc.stderr)[-3000:]

    run = tmp_path / 'run'
    p = subprocess.Popen(_cmd(data, run), cwd=REPO, env=_env(), stdout=subprocess.DEVNULL,
                         stderr=subprocess.DEVNULL, start_new_session=True)
    deadline = time.time() + 600
    # killed once the checkpoint of iteration 2 is complete (last_checkpoint names it)
    while not (run / 'last_checkpoint').exists() and p.poll() is None:
        assert time.time() < deadline
        time.sleep(0.2)
    os.killpg(p.pid, signal.SIGKILL)
    p.wait()
    assert not (run / f'iter_{NUM_SAMPLES}.pth').exists(), 'the run ended before the kill'
    killed_at = open(run / 'last_checkpoint').read().strip()
    proc = subprocess.run(_cmd(data, run, '--resume'), cwd=REPO, env=_env(),
                          capture_output=True, text=True, timeout=600)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out[-3000:]

    a, b = _weights(ref / f'iter_{NUM_SAMPLES}.pth'), _weights(run / f'iter_{NUM_SAMPLES}.pth')
    assert a.keys() == b.keys()
    for k in a:
        torch.testing.assert_close(b[k], a[k], rtol=1e-5, atol=1e-6, msg=k)
    la, lb = _losses(ref), _losses(run)
    resumed = [s for s in lb if s > int(killed_at.rsplit('_', 1)[-1].split('.')[0])]
    assert resumed, (killed_at, lb)
    for s in resumed:
        assert lb[s] == pytest.approx(la[s], rel=1e-5), (s, la, lb)
