"""Every name srcf_uav registers is its own: not taken by mmengine, mmdet or mmdet3d (in
any registry of the same kind), nor by mmdet3d's own projects, which are not installed
with the wheel and so are listed here (their ``__init__``'s registered classes, mmdet3d
v1.4.0: projects/DETR3D, PETR, BEVFusion)."""
import importlib

import mmdet.registry
import mmdet3d.registry
import mmengine.registry
import pytest

import srcf_uav  # noqa: F401  (registers everything)

MMDET3D_PROJECTS = {
    'DETR3D': ['VoVNet', 'DETR3D', 'DETR3DHead', 'Detr3DTransformer',
               'Detr3DTransformerDecoder', 'Detr3DCrossAtten', 'HungarianAssigner3D',
               'BBox3DL1Cost', 'NMSFreeCoder'],
    'PETR': ['AddCamInfo', 'GlobalRotScaleTransImage', 'LidarBox3dVersionTransfrom',
             'PadMultiViewImage', 'ResizeCropFlipImage', 'VoVNetCP', 'PETRHead', 'CPFPN',
             'HungarianAssigner3D', 'NMSFreeCoder', 'BBox3DL1Cost',
             'LearnedPositionalEncoding3D', 'PETRDNTransformer', 'PETRMultiheadAttention',
             'PETRTransformer', 'PETRTransformerDecoder', 'PETRTransformerDecoderLayer',
             'PETRTransformerEncoder', 'PETR', 'SinePositionalEncoding3D'],
    'BEVFusion': ['BEVFusion', 'TransFusionHead', 'ConvFuser', 'ImageAug3D', 'GridMask',
                  'GeneralizedLSSFPN', 'HungarianAssigner3D', 'BBoxBEVL1Cost', 'IoU3DCost',
                  'HeuristicAssigner3D', 'DepthLSSTransform',
                  'BEVLoadMultiViewImageFromFiles', 'BEVFusionSparseEncoder',
                  'TransformerDecoderLayer', 'BEVFusionRandomFlip3D'],
}
KINDS = ('MODELS', 'TASK_UTILS', 'DATASETS', 'TRANSFORMS', 'METRICS', 'VISUALIZERS',
         'HOOKS', 'OPTIM_WRAPPERS', 'MODEL_WRAPPERS', 'LOOPS',
         'RUNNERS')


def _ours():
    """(registry kind, name) of every srcf_uav module in mmdet3d's registries."""
    out = []
    for kind in KINDS:
        reg = getattr(mmdet3d.registry, kind)
        out += [(kind, name) for name, cls in reg.module_dict.items()
                if getattr(cls, '__module__', '').startswith('srcf_uav')]
    return out


def _theirs(kind):
    names = set()
    for pkg in (mmengine.registry, mmdet.registry, mmdet3d.registry):
        reg = getattr(pkg, kind)
        reg.import_from_location()            # mmdet / mmdet3d register lazily
        names |= {n for n, c in reg.module_dict.items()
                  if not getattr(c, '__module__', '').startswith('srcf_uav')}
    return names


def test_we_register_what_the_configs_use():
    ours = {name for _, name in _ours()}
    for name in ('SRCFUAV', 'SRCFUAVHead', 'DVAFusion', 'UAVHungarianAssigner3D',
                 'UAVRadarCameraDataset', 'UAVMetric', 'UAVLocalVisualizer'):
        assert name in ours


@pytest.mark.parametrize('kind', KINDS)
def test_names_unique_against_the_ecosystem(kind):
    ours = [name for k, name in _ours() if k == kind]
    taken = _theirs(kind)
    projects = {n: p for p, names in MMDET3D_PROJECTS.items() for n in names}
    clashes = [n for n in ours if n in taken]
    assert not clashes, f'{kind}: registered by mmengine / mmdet / mmdet3d too: {clashes}'
    clashes = {n: projects[n] for n in ours if n in projects}
    assert not clashes, f'{kind}: also registered by mmdet3d projects: {clashes}'


def test_import_srcf_uav_registers_models():
    # a config with custom_imports=['srcf_uav'] alone must find the model modules
    mod = importlib.import_module('srcf_uav')
    assert mod.SRCFUAV.__module__ == 'srcf_uav.models.srcf_uav'
    assert mmdet3d.registry.MODELS.get('SRCFUAV') is mod.SRCFUAV
