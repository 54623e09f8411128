"""QueryDenoising: the noisy GT queries, their self-attention mask, and their losses through
SRCFUAVHead (the CPU config's model, reduced)."""
import os.path as osp

import pytest
import torch
from mmdet3d.structures import LiDARInstance3DBoxes
from mmengine.config import Config
from mmengine.structures import InstanceData

from _detector_factory import build_model, make_batch, small_model_cfg
from srcf_uav.models.box_coding import CENTER, LOG_SIZE, QUERY_DIM, query_centers
from srcf_uav.models.query_denoising import QueryDenoising

ROOT = osp.abspath(osp.join(osp.dirname(__file__), '..', '..'))
PC_RANGE = [-50.0, -50.0, -2.0, 50.0, 50.0, 30.0]
DN = dict(num_groups=3, centre_noise=1.0, size_noise=0.2)


def _gt(boxes):
    gt = InstanceData()
    gt.bboxes_3d = LiDARInstance3DBoxes(torch.tensor(boxes, dtype=torch.float32).reshape(
        -1, 9), box_dim=9)
    gt.labels_3d = torch.zeros(len(gt.bboxes_3d), dtype=torch.long)
    return gt


def test_attn_mask_by_hand():
    """2 groups of M = 2 slots (sample 0: 2 GTs, sample 1: 1 GT + padding) before Q = 3
    matching queries: a group sees itself only, the matching queries see no DN query, the
    padding slot is hidden from all but itself."""
    valid = torch.tensor([[True, True, True, True], [True, False, True, False]])
    mask = QueryDenoising.attn_mask(valid, 2, 3)
    assert mask.shape == (2, 7, 7)
    expect0 = torch.tensor([[0, 0, 1, 1, 0, 0, 0], [0, 0, 1, 1, 0, 0, 0],
                            [1, 1, 0, 0, 0, 0, 0], [1, 1, 0, 0, 0, 0, 0],
                            [1, 1, 1, 1, 0, 0, 0], [1, 1, 1, 1, 0, 0, 0],
                            [1, 1, 1, 1, 0, 0, 0]], dtype=torch.bool)
    assert torch.equal(mask[0], expect0)
    assert mask[1, :, 1].tolist() == [True, False] + [True] * 5          # padding column
    assert not mask[1].all(-1).any()


def test_noise_bounds_padding_and_labels():
    """3 groups of 2 slots; the noise stays inside 1 m per axis and 0.2 in log size, the
    yaw and velocity are the GT's; sample 1's second slot is padding."""
    torch.manual_seed(0)
    dn = QueryDenoising(num_classes=2, embed_dims=8, pc_range=PC_RANGE, **DN)
    gts = [_gt([[10, 5, 3, 0.6, 0.5, 0.3, 0.4, 2.0, -1.0],
                [-8, 20, 9, 1.0, 1.0, 0.5, -1.0, 0.0, 3.0]]),
           _gt([[0, -30, 1, 0.5, 0.5, 0.3, 2.5, 1.0, 1.0]])]
    gts[1].labels_3d[:] = 1
    out = dn(gts, 'cpu')
    assert out['query_bbox'].shape == (2, 6, QUERY_DIM)
    assert out['query_feat'].shape == (2, 6, 8)
    assert out['valid'].tolist() == [[True] * 6, [True, False] * 3]
    assert out['labels'][1, ::2].tolist() == [1, 1, 1]
    v = out['valid']
    off = (query_centers(out['query_bbox'], PC_RANGE)
           - query_centers(out['target'], PC_RANGE))[v]
    assert off.abs().max() <= 1.0 + 1e-4 and off.abs().max() > 0.1
    dsize = (out['query_bbox'][..., LOG_SIZE] - out['target'][..., LOG_SIZE])[v]
    assert dsize.abs().max() <= 0.2 + 1e-6 and dsize.abs().max() > 0.01
    assert torch.equal(out['query_bbox'][..., 6:], out['target'][..., 6:])
    # the groups are independent draws of the same GT
    assert not torch.allclose(out['query_bbox'][0, 0], out['query_bbox'][0, 2])
    assert torch.equal(out['target'][0, 0], out['target'][0, 2])
    assert ((out['query_bbox'][..., CENTER] > 0) & (out['query_bbox'][..., CENTER] < 1)).all()
    assert dn([_gt([]), _gt([])], 'cpu') is None


def test_bad_settings_raise():
    with pytest.raises(ValueError, match='num_groups'):
        QueryDenoising(num_classes=1, embed_dims=8, pc_range=PC_RANGE, num_groups=0,
                       centre_noise=1.0, size_noise=0.2)
    with pytest.raises(ValueError, match='centre_noise'):
        QueryDenoising(num_classes=1, embed_dims=8, pc_range=PC_RANGE, num_groups=2,
                       centre_noise=-1.0, size_noise=0.2)


def test_srcf_uav_head_trains_dn_queries_without_changing_the_matching_ones():
    """Through SRCFUAVHead (radar queries, DVA fusion, proposals): the matching queries'
    outputs are those without the DN queries (compared in eval mode: the training-mode
    query init draws at random); the DN losses come per layer, their L1 equals the
    hand-computed weighted L1 against the clean GT, they train the class embedding;
    ``loss`` adds DN queries in training only."""
    model = build_model(small_model_cfg(denoising=DN))
    head = model.pts_bbox_head
    assert isinstance(head.denoising, QueryDenoising)
    assert head.denoising.embed.embedding_dim == head.query_init.embed_dims
    inputs, samples = make_batch(seed=0, num_gt=2)
    model.eval()
    feats, radar, metas = model.extract_feat(inputs, samples)
    gts = [s.gt_instances_3d for s in samples]
    dn = head.denoising(gts, feats[0].device)
    out = head(feats, radar, metas, dn)
    plain = head(feats, radar, metas)
    Q = plain['bbox_preds'][-1].shape[1]
    assert out['bbox_preds'][-1].shape[1] == Q and out['dn_bbox_preds'][-1].shape[1] == 6
    assert torch.allclose(out['bbox_preds'][-1], plain['bbox_preds'][-1], atol=1e-5)
    assert torch.allclose(out['cls_scores'][-1], plain['cls_scores'][-1], atol=1e-5)
    losses = head.loss_by_feat(out, metas, gts, [s.gt_instances for s in samples])
    L = head.decoder.num_layers
    assert {f'dn{i}.loss_{k}' for i in range(L) for k in ('cls', 'bbox')} <= set(losses)
    pred = head._to_reg(out['dn_bbox_preds'][-1].float().reshape(-1, QUERY_DIM))
    tgt = head._to_reg(dn['target'].reshape(-1, QUERY_DIM))
    num = float(dn['valid'].sum())                   # 2 samples x 2 GTs x 3 groups
    assert num == 12
    by_hand = ((pred - tgt).abs() * head.code_weights).sum() / num * head.loss_bbox.loss_weight
    assert torch.allclose(losses[f'dn{L - 1}.loss_bbox'], by_hand, rtol=1e-5)
    (losses[f'dn{L - 1}.loss_cls'] + losses[f'dn{L - 1}.loss_bbox']).backward()
    assert head.denoising.embed.weight.grad.abs().sum() > 0
    assert not any(k.startswith('dn') for k in head.loss(feats, radar, metas, gts))
    model.train()
    assert 'dn0.loss_cls' in head.loss(feats, radar, metas, gts)


def test_bevformer_head_rejects_denoising():
    cfg = Config.fromfile(osp.join(ROOT, 'configs', 'baselines',
                                   'bevformer-cpu_r18_3f_192x512_1e_uav.py'))
    cfg.model.pts_bbox_head.denoising = DN
    with pytest.raises(ValueError, match='BEVFormerHead has no query denoising'):
        build_model(cfg.model)
