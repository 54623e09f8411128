"""PolarQueryInit: rays from the camera centre across its FOV (one camera)."""
import math

import numpy as np
import torch
from _detector_factory import camera


def _build(**kw):
    from mmdet3d.registry import MODELS

    import srcf_uav.models  # noqa: F401
    cfg = dict(type='PolarQueryInit', num_rays=4, num_rings=3, ring_range=(3.0, 30.0),
               height=4.0, max_distance=50.0, embed_dims=16,
               pc_range=(-36.0, 0.0, -2.0, 36.0, 36.0, 16.0))
    cfg.update(kw)
    return MODELS.build(cfg)


def _metas(h=64, w=160, shift=None):
    l2i = camera(h, w)
    if shift is not None:       # camera centre moved to `shift` (platform frame)
        t = np.eye(4)
        t[:3, 3] = -np.asarray(shift, float)
        l2i = l2i @ t
    return [dict(lidar2img=[l2i] * 4, img_shape=(h, w))]


def test_column_azimuth_pinhole():
    """Factory camera: fx = cx = w / 2 looking along +y, so column u has the camera ray
    (x_n, 1) in (x, y), x_n = (u - cx) / fx: u = 120 of 160 -> atan2(1, 0.5)."""
    from srcf_uav.models.polar_query_init import column_azimuth
    l2i = torch.as_tensor(camera(64, 160))[None]
    az = column_azimuth(l2i, torch.tensor([[120.0, 0.0, 160.0]], dtype=torch.float64))
    expect = [math.atan2(1, 0.5), math.radians(135), math.radians(45)]
    assert torch.allclose(az[0], torch.tensor(expect, dtype=torch.float64), atol=1e-9)


def test_rays_span_the_fov_from_the_camera_centre():
    init = _build()
    feats = [torch.zeros(1, 16, 8, 20)]
    out = init(feats, None, _metas(shift=(1.0, -2.0, 0.5)))
    geo = out['polar']
    assert torch.allclose(geo['cam_centre'][0], torch.tensor([1.0, -2.0, 0.5]), atol=1e-5)
    assert abs(float(geo['fov'][0]) - math.pi / 2) < 1e-5        # 90 deg: fx = w / 2
    assert abs(float(geo['theta_lo'][0]) - math.pi / 4) < 1e-5
    assert out['query_bbox'].shape == (1, 12, 10) and out['query_feat'].shape == (1, 12, 16)
    from srcf_uav.models.box_coding import query_centers
    c = query_centers(out['query_bbox'], init.pc_range)[0]          # (Q, 3), ray-major
    rel = c[:, :2] - torch.tensor([1.0, -2.0])
    theta = torch.atan2(rel[:, 1], rel[:, 0]).view(4, 3)
    d = rel.norm(dim=-1).view(4, 3)
    # ray i at the centre of sector i: 45 + (i + 0.5) * 22.5 deg; rings 3, 16.5, 30 m
    expect_t = torch.tensor([math.radians(45 + (i + 0.5) * 22.5) for i in range(4)])
    assert torch.allclose(theta, expect_t[:, None].expand(4, 3), atol=2e-3)
    assert torch.allclose(d, torch.tensor([3.0, 16.5, 30.0]).expand(4, 3), atol=0.05)
    assert torch.allclose(c[:, 2], torch.full((12,), 4.0), atol=0.02)


def test_fov_follows_the_image_width_and_gradients():
    init = _build()
    out = init([torch.zeros(1, 16, 8, 10)], None, _metas(w=80))   # fx = 40, W = 80: 90 deg
    assert abs(float(out['polar']['fov'][0]) - math.pi / 2) < 1e-5
    narrow = _metas(w=160)
    narrow[0]['img_shape'] = (64, 80)        # cropped to the left half: 135 .. 90 deg
    geo = init.polar_geometry(narrow, 'cpu')
    assert abs(float(geo['fov'][0]) - math.pi / 4) < 1e-5
    assert abs(float(geo['theta_lo'][0]) - math.pi / 2) < 1e-5
    (out['query_bbox'][..., :3].sum() + out['query_feat'].sum()).backward()
    assert init.polar_logit.grad.abs().sum() > 0 and init.query_embed.weight.grad is not None
