"""Distributed training on CPU processes: the compat step (no-op ``set_device`` without
CUDA, a DDP wrapper that takes a CPU module) and, slow, ``mim train --launcher pytorch``
with 2 gloo processes on SRCF-UAV-cpu, its w/o-DVA-fusion variant and SparseBEV-cpu."""
import os
import os.path as osp
import subprocess
import sys

import pytest
import torch
import torch.distributed as dist

import srcf_uav  # noqa: F401  (registers the wrapper, applies the compat step)
from srcf_uav.engine import UAVDistributedDataParallel, enable_cpu_distributed

REPO = osp.dirname(osp.dirname(osp.dirname(osp.abspath(__file__))))
MIM = osp.join(osp.dirname(sys.executable), 'mim')
sys.path.insert(0, osp.join(REPO, 'tests', 'test_datasets'))
from _info_factory import make_fake_data_root  # noqa: E402


@pytest.mark.skipif(torch.cuda.is_available(), reason='the compat step is for CPU-only torch')
def test_set_device_is_a_no_op_without_cuda():
    assert enable_cpu_distributed()
    torch.cuda.set_device(1)            # would raise on a CPU-only torch without the step


def test_wrapper_takes_a_cpu_module_and_drops_device_ids(tmp_path):
    from mmdet3d.registry import MODEL_WRAPPERS
    from mmengine.registry import MODEL_WRAPPERS as ROOT
    # the runner looks the type up in mmengine's root registry: the scoped name resolves
    assert ROOT.get('mmdet3d.UAVDistributedDataParallel') is UAVDistributedDataParallel
    dist.init_process_group('gloo', init_method=f'file://{tmp_path}/store', rank=0,
                            world_size=1)
    try:
        net = torch.nn.Sequential(torch.nn.Linear(3, 2), torch.nn.Linear(2, 1),
                                  torch.nn.Linear(1, 1))          # last layer unused
        wrapped = MODEL_WRAPPERS.build(dict(type='UAVDistributedDataParallel',
                                            find_unused_parameters=True),
                                       default_args=dict(module=net, device_ids=[0]))
        assert wrapped.device_ids is None and wrapped.find_unused_parameters
        wrapped.module[1](wrapped.module[0](torch.ones(4, 3))).sum().backward()
        assert net[0].weight.grad is not None and net[2].weight.grad is None
    finally:
        dist.destroy_process_group()


VARIANTS = {
    'srcf-uav-cpu': ('configs/srcf_uav/srcf-uav-cpu_r18_4f_192x512_1e_uav.py', []),
    # Table IV's w/o DVA fusion at CPU size: radar encoder and radar self-attention run
    # without gradient, which DDP accepts only with find_unused_parameters
    'wo-dva-fusion-cpu': ('configs/srcf_uav/srcf-uav-cpu_r18_4f_192x512_1e_uav.py',
                          ['model.pts_bbox_head.decoder.layer_cfg.fusion=None']),
    'sparsebev-cpu': ('configs/baselines/sparsebev-cpu_r18_4f_192x512_1e_uav.py', []),
}


@pytest.fixture(scope='module')
def data_root(tmp_path_factory):
    root = tmp_path_factory.mktemp('ddp_data')
    make_fake_data_root(root, num_samples=4, split='train')
    return root


@pytest.mark.slow
@pytest.mark.skipif(not osp.exists(MIM), reason='mim is not beside this python')
@pytest.mark.parametrize('name', list(VARIANTS))
def test_mim_train_two_cpu_processes(name, data_root, tmp_path):
    config, extra = VARIANTS[name]
    work = tmp_path / 'work'
    cmd = [MIM, 'train', 'mmdet3d', config, '--launcher', 'pytorch', '--gpus', '2',
           '--work-dir', str(work), '--cfg-options', 'env_cfg.dist_cfg.backend=gloo',
           f'train_dataloader.dataset.data_root={data_root}/',
           f'val_dataloader.dataset.data_root={data_root}/',
           'val_dataloader.dataset.ann_file=uav_infos_train.pkl',
           'train_dataloader.batch_size=1', 'train_dataloader.num_workers=0',
           'train_dataloader.persistent_workers=False', 'default_hooks.logger.interval=1',
           *extra]
    env = dict(os.environ, OMP_NUM_THREADS='1', MPLBACKEND='Agg')
    proc = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True,
                          timeout=600)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out[-4000:]
    # 4 samples over 2 processes at batch 1: 2 iterations each
    assert 'Epoch(train) [1][2/2]' in out and 'UAVDistributedDataParallel' in out
    assert (work / 'epoch_1.pth').is_file()
