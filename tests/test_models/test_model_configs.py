"""The model configs parse, compose the intended modules, and build."""
import glob
import os.path as osp

import pytest
from mmengine.config import Config

from _detector_factory import build_model, key_frame_batch

ROOT = osp.abspath(osp.join(osp.dirname(__file__), '..', '..'))
CONFIGS = sorted(glob.glob(osp.join(ROOT, 'configs', 'srcf_uav', '*.py'))
                 + glob.glob(osp.join(ROOT, 'configs', 'baselines', '*.py'))
                 + glob.glob(osp.join(ROOT, 'configs', 'ablations', '*.py')))
LONG_X4_3E = 'srcf-uav-cpu_r18_4f_192x512_3e_uav-x4.py'   # refines, does not rescore
LONG_X8_3E = 'srcf-uav-cpu_r18_4f_192x512_3e_uav-x8.py'   # on 8x the recordings, rescores


def _layer(cfg):
    return cfg.model.pts_bbox_head.decoder.layer_cfg


def _check_bevformer(cfg, name):
    """BEVFormer rows: image only, no query_init (its own queries), 3 frames in the
    loaders and the head, BEVFormer-tiny / -small's layer and query counts."""
    m = cfg.model
    head = m.pts_bbox_head
    assert m.radar_encoder is None and head.query_init is None
    assert head.type == 'BEVFormerHead' and head.encoder.pc_range == cfg.point_cloud_range
    frames = [p.num_frames for p in (cfg.train_dataloader.dataset.pipeline[0],
                                     cfg.test_pipeline[0])]
    assert frames == [3, 3] and head.num_frames == 3
    if 'cpu' in name:
        assert head.decoder.num_query == 90 and head.decoder.num_layers == 3
        return
    assert head.encoder.num_layers == 3
    assert head.decoder.num_query == 900 and head.decoder.num_layers == 6
    assert m.img_neck.num_outs == 1 and m.img_backbone.out_indices == (3, )  # C5 only
    assert m.img_backbone.depth == (101 if 'small' in name else 50)
    if 'small' in name:
        assert cfg.train_dataloader.dataset.pipeline[3].final_size == (640, 1664)


def _check_racformer(cfg, name):
    """RaCFormer rows: radar pillar BEV encoder, polar queries (the CPU row: SRCF-UAV-cpu's
    60; the paper rows: RaCFormer's 900 = 150 x 6), one ray radius per layer, shrinking."""
    m = cfg.model
    head = m.pts_bbox_head
    assert m.radar_encoder.type == 'RadarPillarBEVEncoder' and head.type == 'RaCFormerHead'
    assert head.query_init.type == 'PolarQueryInit' and head.view_transform.level >= 0
    assert head.train_cfg.assigner.type == 'PolarHungarianAssigner3D'
    assert _layer(cfg).radar_attn is None and _layer(cfg).fusion is None
    q = head.query_init.num_rays * head.query_init.num_rings
    radius = head.decoder.ray_radius
    assert len(radius) == head.decoder.num_layers and list(radius) == sorted(radius)[::-1]
    assert cfg._table_row.modality == 'Img+Rad'
    if 'cpu' in name:
        assert q == 60 and head.decoder.num_layers == 3 and m.img_backbone.depth == 18
        return
    assert q == 900 and head.decoder.num_layers == 6
    assert m.img_backbone.depth == (101 if 'small' in name else 50)
    if 'small' in name:
        assert cfg.train_dataloader.dataset.pipeline[3].final_size == (640, 1664)


def _check_centerfusion(cfg, name):
    """CenterFusion rows: one frame in the loaders, the raw radar points, a CenterNet head
    on the stride-4 FPN level 0 with the frustum association, the backbone of its size."""
    m = cfg.model
    head = m.pts_bbox_head
    assert head.type == 'CenterFusionHead' and 'query_init' not in head
    assert m.radar_encoder.type == 'RadarPointsEncoder'
    assert head.association.type == 'FrustumRadarAssociation' and head.feat_level == 0
    frames = [p.num_frames for p in (cfg.train_dataloader.dataset.pipeline[0],
                                     cfg.test_pipeline[0])]
    assert frames == [1, 1]
    assert m.img_backbone.out_indices == (0, 1, 2, 3)          # FPN level 0 = stride 4
    assert cfg._table_row.modality == 'Img+Rad'
    assert m.img_backbone.depth == {'cpu': 18, 'tiny': 50, 'small': 101}[
        name.split('_')[0].split('-')[1]]
    if 'small' in name:
        assert cfg.train_dataloader.dataset.pipeline[3].final_size == (640, 1664)


def _check_rcm_fusion(cfg, name):
    """RCM-Fusion rows: radar pillar BEV, one frame in the loaders and the head, 2 encoder
    layers with the radar-guided attention and gating, the instance-level refinement."""
    m = cfg.model
    head = m.pts_bbox_head
    assert m.radar_encoder.type == 'RadarPillarBEVEncoder' and head.query_init is None
    assert head.type == 'RCMFusionHead' and head.encoder.type == 'RCMFusionEncoder'
    assert head.encoder.num_layers == 2 and head.encoder.layer_cfg.gating_kernel == 7
    assert head.refine.type == 'InstanceLevelFusion' and head.loss_refine.loss_weight == 0.25
    frames = [p.num_frames for p in (cfg.train_dataloader.dataset.pipeline[0],
                                     cfg.test_pipeline[0])]
    assert frames == [1, 1] and head.num_frames == 1
    assert cfg._table_row.modality == 'Img+Rad'
    if 'cpu' in name:
        assert head.decoder.num_query == 90 and m.img_backbone.depth == 18
        return
    assert head.decoder.num_query == 900 and head.num_refine == 300
    assert m.img_neck.num_outs == 4 and head.encoder.num_levels == 4
    assert m.img_backbone.depth == (101 if 'small' in name else 50)
    if 'small' in name:
        assert cfg.train_dataloader.dataset.pipeline[3].final_size == (640, 1664)


@pytest.mark.parametrize('path', CONFIGS, ids=lambda p: osp.basename(p))
def test_config_parses(path):
    cfg = Config.fromfile(path)
    m = cfg.model
    assert m.type == 'SRCFUAV' and m.data_preprocessor.type == 'Det3DDataPreprocessor'
    assert cfg.custom_imports.imports == ['srcf_uav']   # the package registers everything
    assert cfg.default_scope == 'mmdet3d'
    qi = m.pts_bbox_head.get('query_init')
    name = osp.basename(path)
    if name.startswith('centerfusion'):
        _check_centerfusion(cfg, name)
        return
    if name.startswith('bevformer'):
        _check_bevformer(cfg, name)
        return
    if name.startswith('rcm-fusion'):
        _check_rcm_fusion(cfg, name)
        return
    if name.startswith('racformer'):
        _check_racformer(cfg, name)
        return
    if name.startswith('sparsebev'):
        assert m.radar_encoder is None and _layer(cfg).fusion is None
        assert _layer(cfg).radar_attn is None and qi.num_radar == qi.num_proposal == 0
    if 'wo-dva-fusion' in name:
        assert _layer(cfg).fusion is None
    if 'wo-radar-self-attn' in name:
        assert _layer(cfg).radar_attn is None
    if 'fusion-cross-attn' in name:
        assert _layer(cfg).fusion.type == 'RadarCrossAttentionFusion'
    if 'fusion-rar' in name:
        assert _layer(cfg).fusion.type == 'RARFusion'
    if 'init-rayformer' in name:
        assert qi.proposal_mode == 'bev' and qi.num_radar == 0
    q = qi.num_uniform + qi.num_radar + qi.num_proposal
    if name.startswith('sparsebev') and 'cpu' in name:
        # the CPU baseline keeps the paper's 1.5x ratio to SRCF-UAV's query count
        srcf = Config.fromfile(osp.join(ROOT, 'configs', 'srcf_uav',
                                        'srcf-uav-cpu_r18_4f_192x512_1e_uav.py'))
        sq = srcf.model.pts_bbox_head.query_init
        assert q == 1.5 * (sq.num_uniform + sq.num_radar + sq.num_proposal)
    elif name.startswith('sparsebev'):
        assert q == 900                        # SparseBEV's published query count
    elif 'tiny' in name or 'small' in name or name.startswith('srcf-uav-cpu'):
        # every SRCF-UAV row (full model and each ablation) keeps the same Q
        assert q == cfg.num_queries and qi.num_radar in (0, cfg.num_radar)
    if 'tiny' in name and 'cpu' not in name:
        assert m.img_backbone.depth == 50
        assert m.pts_bbox_head.decoder.num_layers == 5
    # sampling points per frame and adaptive mixing: SparseBEV keeps its own mixing (Pout
    # 128 at the paper sizes, full-rank generators); the SRCF-UAV paper rows use the
    # leaner one; the CPU rows full rank; every row samples SparseBEV's 4 points
    mix = (_layer(cfg).num_points, _layer(cfg).out_points, _layer(cfg).generator_dims)
    if name.startswith('sparsebev'):
        assert mix == ((4, 32, None) if 'cpu' in name else (4, 128, None))
    elif 'cpu' in name:
        assert mix == (4, 32, None)
    else:
        assert mix == (cfg.num_sampling_points, cfg.mixing_out_points,
                       cfg.mixing_generator_dims) == (4, 32, 64)
    if 'small' in name:
        assert m.img_backbone.depth == 101
        assert cfg.train_dataloader.dataset.pipeline[3].final_size == (640, 1664)


@pytest.mark.parametrize('name', [
    'srcf_uav/srcf-uav-tiny_r50_4f_320x832_36e_uav.py',
    'baselines/sparsebev-tiny_r50_4f_320x832_36e_uav.py',
    'baselines/bevformer-tiny_r50_3f_320x832_36e_uav.py',
    'baselines/racformer-tiny_r50_4f_320x832_36e_uav.py',
    'ablations/srcf-uav-tiny-fusion-rar_r50_4f_320x832_36e_uav.py'])
def test_config_builds(name):
    cfg = Config.fromfile(osp.join(ROOT, 'configs', name))
    model = build_model(cfg.model)
    if 'bevformer' in name:
        assert type(model.pts_bbox_head).__name__ == 'BEVFormerHead'
        assert model.pts_bbox_head.query_init is None
        return
    if 'racformer' in name:
        assert type(model.pts_bbox_head).__name__ == 'RaCFormerHead'
        assert model.pts_bbox_head.query_init.num_queries == 900
        return
    lc = _layer(cfg)
    if lc.fusion is not None:
        assert model.pts_bbox_head.decoder.layers[0].fusion is not None


def test_schedule_paramwise():
    cfg = Config.fromfile(osp.join(ROOT, 'configs', 'srcf_uav',
                                   'srcf-uav-tiny_r50_4f_320x832_36e_uav.py'))
    ow = cfg.optim_wrapper
    assert ow.optimizer.type == 'AdamW' and ow.optimizer.lr == 2e-4
    assert ow.optimizer.weight_decay == 0.01 and ow.clip_grad.max_norm == 35
    keys = ow.paramwise_cfg.custom_keys
    assert keys['img_backbone'].lr_mult == 0.1 and keys['sampling_offset'].lr_mult == 0.1
    assert cfg.param_scheduler[0].end == 500 and cfg.train_cfg.max_epochs == 36
    # the custom key matches the sampling module's parameter name
    model = build_model(cfg.model)
    names = [n for n, _ in model.named_parameters()]
    assert any('sampling_offset' in n for n in names)


ROWS = sorted(glob.glob(osp.join(ROOT, 'configs', 'ablations', '*.py'))
              + glob.glob(osp.join(ROOT, 'configs', 'baselines', '*tiny*.py'))
              + glob.glob(osp.join(ROOT, 'configs', 'srcf_uav', '*tiny*.py')))


def _run_row(path, shrink: bool):
    cfg = Config.fromfile(path)
    m = cfg.model
    m.img_backbone.update(depth=18, init_cfg=None)
    m.img_neck.in_channels = [64, 128, 256, 512][-len(m.img_neck.in_channels):]
    qi_cfg = m.pts_bbox_head.get('query_init')
    if m.pts_bbox_head.type == 'CenterFusionHead':
        return _run_centerfusion_row(m, shrink)
    if m.pts_bbox_head.type == 'RCMFusionHead':
        return _run_rcm_fusion_row(m, shrink)
    if qi_cfg is None:          # BEVFormer: its own queries; shrink its grid and layers
        return _run_bevformer_row(m, shrink)
    if qi_cfg.type == 'PolarQueryInit':
        return _run_racformer_row(m, shrink)
    if shrink:
        # the same sources and modes, a tenth of the queries (at least one proposal's
        # depths where the row has proposal queries) and 2 layers
        depths = qi_cfg.proposal_depths.num_depths
        qi_cfg.num_uniform //= 10
        qi_cfg.num_radar //= 10
        if qi_cfg.num_proposal:
            qi_cfg.num_proposal = max(1, qi_cfg.num_proposal // 10 // depths) * depths
        m.pts_bbox_head.decoder.num_layers = 2
    model, losses = _loss_and_predict(m)
    qi = model.pts_bbox_head.query_init
    # every SRCF-UAV row keeps the proposal head and its 2D auxiliary loss, also the init
    # rows without proposal queries (only the initialisation differs); SparseBEV has none
    name = osp.basename(path)
    assert (qi.proposal_head is None) == name.startswith('sparsebev'), name
    assert any(k.startswith('proposal') for k in losses) == (qi.proposal_head is not None)
    layer = model.pts_bbox_head.decoder.layers[0]
    fusion = cfg.model.pts_bbox_head.decoder.layer_cfg.fusion
    assert (layer.fusion is None) == (fusion is None)
    if fusion is not None:
        assert type(layer.fusion).__name__ == fusion.type


def _loss_and_predict(m, inputs=None, samples=None):
    """Build ``m``, run ``loss`` (finite) and ``predict`` (2 samples, 9-d boxes) on the
    generated batch (or the one given); returns the model and the losses."""
    import torch

    from _detector_factory import make_batch
    if inputs is None:
        inputs, samples = make_batch(seed=1)
    model = build_model(m)
    model.train()
    with torch.no_grad():
        losses = model.loss(inputs, samples)
    assert all(torch.isfinite(v).all() for k, v in losses.items() if 'loss' in k)
    model.eval()
    with torch.no_grad():
        preds = model.predict(inputs, samples)
    assert len(preds) == 2 and preds[0].pred_instances_3d.bboxes_3d.tensor.shape[-1] == 9
    return model, losses


def _run_bevformer_row(m, shrink: bool):
    head = m.pts_bbox_head
    if shrink:
        head.decoder.num_query //= 10
        head.decoder.num_layers = head.encoder.num_layers = 2
        head.encoder.bev_h //= 4
        head.encoder.bev_w //= 4
    _, losses = _loss_and_predict(m)
    assert not any(k.startswith('proposal') for k in losses)       # no proposal network
    assert f'd{head.decoder.num_layers - 2}.loss_cls' in losses


def _run_rcm_fusion_row(m, shrink: bool):
    head = m.pts_bbox_head
    if shrink:      # a tenth of the queries / refined boxes, 2 decoder layers, 1/4 the BEV
        head.decoder.num_query //= 10
        head.num_refine //= 10
        head.decoder.num_layers = 2
        head.encoder.bev_h //= 4
        head.encoder.bev_w //= 4
    _, losses = _loss_and_predict(m, *key_frame_batch(seed=1))
    assert 'refine.loss_bbox' in losses and not any(k.startswith('proposal') for k in losses)


def _run_racformer_row(m, shrink: bool):
    import torch

    from _detector_factory import make_batch
    head = m.pts_bbox_head
    if shrink:      # a tenth of the rays, 2 layers, half the depth bins, 2 m BEV cells
        head.query_init.num_rays //= 10
        head.decoder.num_layers = 2
        head.decoder.ray_radius = head.decoder.ray_radius[:2]
        head.view_transform.num_depth_bins //= 2
        head.view_transform.bev_cell = m.radar_encoder.pillar_size = (2.0, 2.0)
    inputs, samples = make_batch(seed=1)
    # the configs' radar_use_dim 6: a dt channel (4 sweeps, 0.05 s apart)
    inputs['points'] = [torch.cat([p, -0.05 * (torch.arange(len(p)) % 4)[:, None]], 1)
                        for p in inputs['points']]
    _, losses = _loss_and_predict(m, inputs, samples)
    assert 'loss_depth' in losses and not any(k.startswith('proposal') for k in losses)


def _run_centerfusion_row(m, shrink: bool):
    head = m.pts_bbox_head
    if shrink:                  # narrower heads
        head.head_channels = head.sec_head_channels = 32
    _, losses = _loss_and_predict(m, *key_frame_batch(seed=1))
    assert 'loss_depth_sec' in losses and 'loss_velocity' in losses


@pytest.mark.parametrize('path', ROWS, ids=lambda p: osp.basename(p))
def test_every_init_mode_and_fusion_variant_runs(path):
    """Each row of Tables IV / VI (and the baselines) builds from its config and runs loss
    and predict with its query sources, init mode and fusion as configured (ResNet-18 and a
    tenth of the queries keep it small; the slow twin runs the configured sizes)."""
    _run_row(path, shrink=True)


@pytest.mark.slow
@pytest.mark.parametrize('path', ROWS, ids=lambda p: osp.basename(p))
def test_every_row_runs_at_configured_size(path):
    _run_row(path, shrink=False)


@pytest.mark.parametrize('path', CONFIGS, ids=lambda p: osp.basename(p))
def test_loops_are_consistent_for_the_runner(path):
    """mmengine's Runner refuses a val/test loop without its loader or evaluator: every
    config trains with `mim train` as is."""
    cfg = Config.fromfile(path)
    for split in ('val', 'test'):
        parts = [cfg.get(f'{split}_dataloader'), cfg.get(f'{split}_cfg'),
                 cfg.get(f'{split}_evaluator')]
        assert all(p is None for p in parts) or all(p is not None for p in parts), split
        # every config evaluates with UAVMetric on its own test pipeline (image size)
        assert cfg[f'{split}_evaluator']['type'] == 'UAVMetric', split
        assert cfg[f'{split}_dataloader']['dataset']['pipeline'] == cfg.test_pipeline, split
        assert cfg[f'{split}_evaluator']['table_row']['method'], split


@pytest.mark.parametrize('path', CONFIGS, ids=lambda p: osp.basename(p))
def test_backbone_checkpoint_from_cfg_options(path, tmp_path):
    """`--cfg-options model.backbone_checkpoint=PATH` reaches every config's backbone as a
    Pretrained init_cfg (the ResNet is built, not just the dict): built with one, the
    paper configs keep their frozen stem / BN statistics; without, they train from
    scratch."""
    from mmdet3d.registry import MODELS
    cfg = Config.fromfile(path)
    ckpt = str(tmp_path / 'resnet.pth')
    cfg.merge_from_dict({'model.backbone_checkpoint': ckpt})
    cfg.model.pop('data_preprocessor', None)
    bb_cfg = cfg.model.img_backbone
    model = MODELS.build(cfg.model)
    assert model.img_backbone.init_cfg == dict(type='Pretrained', checkpoint=ckpt)
    assert model.img_backbone.frozen_stages == bb_cfg.get('frozen_stages', -1)
    plain = Config.fromfile(path).model
    plain.pop('data_preprocessor', None)
    scratch = MODELS.build(plain)
    assert scratch.img_backbone.frozen_stages == -1 and not scratch.img_backbone.norm_eval


def test_backbone_checkpoint_is_loaded(tmp_path):
    """A local checkpoint written by the test is what init_weights loads."""
    import torch
    from mmdet3d.registry import MODELS
    path = osp.join(ROOT, 'configs', 'srcf_uav', 'srcf-uav-cpu_r18_4f_192x512_1e_uav.py')
    cfg = Config.fromfile(path)
    cfg.model.pop('data_preprocessor', None)
    donor = MODELS.build(cfg.model).img_backbone
    for p in donor.parameters():
        torch.nn.init.constant_(p, 0.125)
    ckpt = str(tmp_path / 'r18.pth')
    torch.save({'state_dict': donor.state_dict()}, ckpt)
    cfg.merge_from_dict({'model.backbone_checkpoint': ckpt})
    model = MODELS.build(cfg.model)
    model.init_weights()
    for name, p in model.img_backbone.named_parameters():
        assert torch.all(p == 0.125), name


def test_ray_refine_on_the_cpu_configs_and_settable_from_cfg_options():
    """SRCF-UAV-cpu refines and rescores at test time (HeatmapRayRefiner, window 2, score
    weight 0.2; the 3-epoch x4 schedule refines without rescoring, 0); the baselines without
    a proposal heatmap switch it off; `--cfg-options` changes or drops it."""
    from mmdet3d.registry import MODELS
    from mmengine.config import DictAction
    import argparse
    cpu = osp.join(ROOT, 'configs', 'srcf_uav', 'srcf-uav-cpu_r18_4f_192x512_1e_uav.py')
    for path in CONFIGS:
        cfg = Config.fromfile(path)
        head = cfg.model.pts_bbox_head
        refine = (head.get('test_cfg') or {}).get('ray_refine')
        if osp.basename(path).startswith('srcf-uav-cpu'):
            weight = 0.0 if osp.basename(path) == LONG_X4_3E else 0.2
            assert refine == dict(window=2, score_thr=0.05, score_weight=weight), path
        else:
            assert refine is None, path
    parser = argparse.ArgumentParser()
    parser.add_argument('--cfg-options', nargs='+', action=DictAction)
    for opt, want in (('model.pts_bbox_head.test_cfg.ray_refine.window=3', (3, 0.2)),
                      ('model.pts_bbox_head.test_cfg.ray_refine.score_weight=0', (2, 0.0)),
                      ('model.pts_bbox_head.test_cfg.ray_refine=None', None)):
        cfg = Config.fromfile(cpu)
        cfg.merge_from_dict(parser.parse_args(['--cfg-options', opt]).cfg_options)
        cfg.model.pop('data_preprocessor', None)
        refiner = MODELS.build(cfg.model).pts_bbox_head.ray_refiner
        got = None if refiner is None else (refiner.window, refiner.score_weight)
        assert got == want, opt


@pytest.mark.parametrize('name,epochs,val_begin,score_weight', [
    (LONG_X4_3E, 3, 2, 0.0),
    (LONG_X8_3E, 3, 2, 0.2),
    ('srcf-uav-cpu_r18_4f_192x512_5e_uav-x4.py', 5, 4, 0.2)])
def test_long_schedules_are_the_cpu_model_for_more_epochs(name, epochs, val_begin,
                                                          score_weight):
    """srcf-uav-cpu_*_{3,5}e_uav-x4 / -x8: the 1-epoch CPU config's model (the 3-epoch x4
    one without the score fusion), optimiser and test-time refinement, the cosine decay
    over all epochs, validations from val_begin on."""
    base = Config.fromfile(osp.join(ROOT, 'configs', 'srcf_uav',
                                    'srcf-uav-cpu_r18_4f_192x512_1e_uav.py'))
    cfg = Config.fromfile(osp.join(ROOT, 'configs', 'srcf_uav', name))
    assert cfg.model.pts_bbox_head.test_cfg.ray_refine.score_weight == score_weight
    base.model.pts_bbox_head.test_cfg.ray_refine.score_weight = score_weight
    assert cfg.model == base.model and cfg.optim_wrapper == base.optim_wrapper
    assert cfg.train_dataloader == base.train_dataloader
    assert (cfg.train_cfg.max_epochs, cfg.train_cfg.val_begin, cfg.train_cfg.val_interval) \
        == (epochs, val_begin, 1)
    warmup, cosine = cfg.param_scheduler
    assert warmup.end == base.warmup_iters
    assert cosine.T_max == cosine.end == epochs and cosine.convert_to_iter_based
    assert cosine.eta_min_ratio == base.param_scheduler[1].eta_min_ratio
