"""Generated batches and a small SRCF-UAV for the head / detector tests.

The camera looks north (+y) from the platform origin with a pinhole K; every sample has
V = 4 frames x 1 camera (key first, 0.1 s apart), a drone drawn as a bright square where
its box centre projects (moved back in time by its velocity for the history frames), and
radar points (x, y, z, rcs, v_r) around the drone (or none).
"""
import contextlib
import copy

import numpy as np
import torch
from mmdet3d.structures import Det3DDataSample, LiDARInstance3DBoxes
from mmengine.config import Config
from mmengine.structures import InstanceData

CPU_CONFIG = 'configs/srcf_uav/srcf-uav-cpu_r18_4f_192x512_1e_uav.py'
PLATFORM2CAM_ROT = np.array([[1., 0., 0.], [0., 0., -1.], [0., 1., 0.]])
NUM_FRAMES = 4
FRAME_DT = 0.1
T0 = 1.7e9        # absolute seconds: the float64 -> float32 path matters


def camera(h, w):
    K = np.array([[0.5 * w, 0, 0.5 * w], [0, 0.5 * w, 0.5 * h], [0, 0, 1.]])
    l2c = np.eye(4)
    l2c[:3, :3] = PLATFORM2CAM_ROT
    k4 = np.eye(4)
    k4[:3, :3] = K
    return k4 @ l2c


def project(l2i, xyz):
    p = l2i @ np.append(xyz, 1.0)
    return p[:2] / p[2], p[2]


def make_sample(rng, h=64, w=160, num_radar=8, num_gt=1, centre=None):
    """(imgs (V, 3, H, W) normalised, points (N, 5), Det3DDataSample)."""
    l2i = camera(h, w)
    imgs = rng.normal(0, 0.3, size=(NUM_FRAMES, 3, h, w)).astype(np.float32)
    boxes = []
    for g in range(num_gt):
        if centre is not None and g == 0:
            c = np.asarray(centre, float)
        else:
            c = np.array([rng.uniform(-6, 6), rng.uniform(10, 25), rng.uniform(1, 6)])
        v = rng.uniform(-3, 3, size=2)
        lwh = np.array([0.35, 0.3, 0.12])
        yaw = rng.uniform(-np.pi, np.pi)
        boxes.append(np.r_[c[:2], c[2] - lwh[2] / 2, lwh, yaw, v])
        for f in range(NUM_FRAMES):
            cf = c.copy()
            cf[:2] -= v * f * FRAME_DT
            (u, vv), d = project(l2i, cf)
            r = max(2, int(round(60 / d)))
            u0, v0 = int(round(u)), int(round(vv))
            imgs[f, :, max(0, v0 - r):v0 + r, max(0, u0 - r):u0 + r] = 2.0
    boxes = np.array(boxes, np.float32).reshape(-1, 9)
    pts = []
    for b in boxes:
        c = b[:3] + np.array([0, 0, b[5] / 2])
        for _ in range(num_radar):
            p = c + rng.normal(0, 0.2, size=3)
            vr = float(b[7:9] @ (c[:2] / np.linalg.norm(c[:2])))
            pts.append([*p, rng.uniform(-10, 0), vr])
    points = torch.tensor(np.array(pts, np.float32).reshape(-1, 5))

    ds = Det3DDataSample()
    ds.set_metainfo(dict(
        lidar2img=[l2i.copy() for _ in range(NUM_FRAMES)],
        img_timestamp=np.array([T0 - f * FRAME_DT for f in range(NUM_FRAMES)], np.float64),
        radar_origin=np.array([0.06, 0.0, -0.04], np.float32),
        img_shape=(h, w), pad_shape=(h, w), num_views=NUM_FRAMES, num_frames=NUM_FRAMES,
        num_cams=1, box_type_3d=LiDARInstance3DBoxes))
    gt3d = InstanceData()
    gt3d.bboxes_3d = LiDARInstance3DBoxes(torch.from_numpy(boxes), box_dim=9)
    gt3d.labels_3d = torch.zeros(len(boxes), dtype=torch.long)
    ds.gt_instances_3d = gt3d
    gt2d = InstanceData()
    b2d = []
    for b in boxes:
        (u, vv), d = project(l2i, b[:3] + np.array([0, 0, b[5] / 2]))
        r = max(2, 60 / d)
        b2d.append([u - r, vv - r, u + r, vv + r])
    gt2d.bboxes = torch.tensor(np.array(b2d, np.float32).reshape(-1, 4))
    gt2d.labels = torch.zeros(len(boxes), dtype=torch.long)
    ds.gt_instances = gt2d
    return torch.from_numpy(imgs), points, ds


def make_batch(seed=0, num_samples=2, empty_radar=(1,), **kw):
    rng = np.random.default_rng(seed)
    imgs, points, samples = [], [], []
    for i in range(num_samples):
        im, pt, ds = make_sample(rng, num_radar=0 if i in empty_radar else 8, **kw)
        ds.set_metainfo(dict(pad_shape=tuple(im.shape[-2:]),
                             batch_input_shape=tuple(im.shape[-2:])))
        imgs.append(im)
        points.append(pt)
        samples.append(ds)
    return dict(imgs=torch.stack(imgs), points=points), samples


def key_frame_batch(**kw):
    """``make_batch(**kw)`` cut to its key frame (the one-frame configs' ``num_frames=1``)."""
    inputs, samples = make_batch(**kw)
    inputs = dict(inputs, imgs=inputs['imgs'][:, :1].contiguous())
    for s in samples:
        meta = s.metainfo
        s.set_metainfo(dict(lidar2img=meta['lidar2img'][:1],
                            img_timestamp=meta['img_timestamp'][:1], num_views=1,
                            num_frames=1))
    return inputs, samples


def small_model_cfg(**head_overrides):
    """The CPU config's model, smaller still (queries, layers) for fast tests."""
    cfg = Config.fromfile(CPU_CONFIG)
    model = copy.deepcopy(cfg.model)
    qi = model.pts_bbox_head.query_init
    qi.num_uniform, qi.num_radar = 24, 8
    qi.num_proposal = 2 * 4
    qi.proposal_head.num_proposals = 2
    qi.proposal_depths = dict(depth_min=3.0, depth_max=30.0, num_depths=4)
    model.pts_bbox_head.decoder.num_layers = 2
    for k, v in head_overrides.items():
        model.pts_bbox_head[k] = v
    return model


def build_model(model_cfg=None, seed=0):
    import logging

    from mmdet3d.registry import MODELS
    from mmengine.logging import MMLogger
    from mmengine.registry import init_default_scope

    import srcf_uav.models  # noqa: F401
    init_default_scope('mmdet3d')
    torch.manual_seed(seed)
    model = MODELS.build(model_cfg if model_cfg is not None else small_model_cfg())
    logger = MMLogger.get_current_instance()
    level = logger.level
    logger.setLevel(logging.WARNING)   # init_weights logs every parameter at INFO
    try:
        model.init_weights()
    finally:
        logger.setLevel(level)
    return model


def train_steps(model, inputs, samples, steps, lr, decay_at=None, context=None, on_step=None):
    """AdamW steps on one batch (lr x 0.1 from ``decay_at`` x steps); ``context(model)``
    (e.g. an optim wrapper's ``optim_context``) wraps each forward; ``on_step(losses)``
    sees each step's loss dict. Returns the total loss per step."""
    opt = torch.optim.AdamW(model.parameters(), lr=lr, weight_decay=0.0)
    model.train()
    hist = []
    for step in range(steps):
        if decay_at is not None and step == int(decay_at * steps):
            for group in opt.param_groups:       # settle: lr x 0.1 for the last steps
                group['lr'] = lr * 0.1
        with (context(model) if context is not None else contextlib.nullcontext()):
            losses = model.loss(inputs, samples)
        total = sum(v for k, v in losses.items() if 'loss' in k)
        opt.zero_grad()
        total.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 35)
        opt.step()
        hist.append(float(total.detach()))
        if on_step is not None:
            on_step(losses)
    return hist


def top_box_errors(model, inputs, samples):
    """Centre distance (m) of each sample's top-scored box to its GT's."""
    model.eval()
    with torch.no_grad():
        out = model.predict(inputs, samples)
    model.train()
    errs = []
    for o, s in zip(out, samples):
        p = o.pred_instances_3d
        assert len(p.scores_3d) > 0
        gt = s.gt_instances_3d.bboxes_3d.gravity_center[0]
        errs.append(float((p.bboxes_3d.gravity_center[0] - gt).norm()))
    return errs
