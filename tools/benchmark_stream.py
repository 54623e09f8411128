"""Latency of streaming inference (``UAVStreamInferencer``: each camera frame encoded once)
against the full recompute (``SRCFUAV.predict`` on the key + 3 history frames).

    python tools/benchmark_stream.py [--config CFG] [--threads 2] [--iters 20] [--bf16]
        [--key-every 6] [--e2e-frames 60] [--src-size 1080 1920] [--img-size H W]

Random weights (latency only), batch 1, CPU. Synthetic camera frames of ``--src-size``
(a smooth scene with a bright moving square, JPEG-encoded once; a mild radial distortion
so that the loader's deferred undistortion runs) and ``--radar-points`` random radar points
on key frames. Prints, per key frame (medians over ``--iters`` after ``--warmup``):

- streaming: ``push`` of a key frame with a full cache, split into the per-frame
  preprocessing (undistort + resize/crop as the test pipeline, normalisation) and the
  model part (one frame's backbone + neck + the head), which the ratios use;
- full: ``model.predict`` on the same 4 preprocessed frames (the images' preprocessing
  not included);
- one frame's backbone + neck (``SRCFUAV._encode_images``);
- the ratios streaming / full (target <= 0.35) and streaming / (one-frame backbone +
  neck) (target <= 1.2);
- end to end: every camera frame JPEG-decoded (``cv2.imdecode``) and pushed, every
  ``--key-every``-th a key frame (camera 30 fps vs 5 Hz key frames: 6): frames per second
  and the image encoder's call count (one per frame).

``--profile-head N`` also prints ``torch.profiler``'s operator table (grouped by input
shape, by self CPU time) of N streaming key frames' part after the encode
(``UAVStreamInferencer._predict``: cached levels stacked, radar encoder, head, decoding).

The history stride and the gap that resets the cache come from the converter config
(``history_stride``, ``(history_stride + history_gap_tolerance) / --fps``).
"""
import argparse
import os.path as osp
import statistics
import time
from contextlib import nullcontext
from typing import Dict, List, Optional

import cv2
import numpy as np

REPO = osp.dirname(osp.dirname(osp.abspath(__file__)))
CPU_CONFIG = osp.join(REPO, 'configs/srcf_uav/srcf-uav-cpu_r18_4f_192x512_1e_uav.py')
CONVERTER_CONFIG = osp.join(REPO, 'configs/converters/uav_default.py')
# platform (x right, y forward, z up) -> camera (x right, y down, z forward): looks along +y
PLATFORM2CAM_ROT = np.array([[1., 0., 0.], [0., 0., -1.], [0., 1., 0.]])


def camera(h: int, w: int, hfov_deg: float):
    """``K`` (3, 3), ``lidar2img`` (4, 4) of a camera looking along +y."""
    f = 0.5 * w / np.tan(np.radians(hfov_deg) / 2)
    K = np.array([[f, 0, 0.5 * w], [0, f, 0.5 * h], [0, 0, 1.]])
    l2c = np.eye(4)
    l2c[:3, :3] = PLATFORM2CAM_ROT
    k4 = np.eye(4)
    k4[:3, :3] = K
    return K, k4 @ l2c


def synthetic_jpegs(h: int, w: int, num: int, quality: int, seed: int = 0) -> List[bytes]:
    """``num`` JPEG frames: a vertical sky gradient, mild noise, a square moving right."""
    rng = np.random.default_rng(seed)
    sky = np.linspace(200, 120, h, dtype=np.float32)[:, None, None] * np.ones((1, w, 3))
    out = []
    side = max(2, min(h, w) // 40)
    for i in range(num):
        img = sky + rng.normal(0, 4, size=(h, w, 3))
        u = int(w * (0.3 + 0.4 * i / max(1, num - 1)))
        v = h // 2
        img[v - side:v + side, u - side:u + side] = 30
        ok, buf = cv2.imencode('.jpg', np.clip(img, 0, 255).astype(np.uint8),
                               [cv2.IMWRITE_JPEG_QUALITY, quality])
        assert ok
        out.append(buf.tobytes())
    return out


def median_ms(xs: List[float]) -> float:
    return 1e3 * statistics.median(xs)


def ratios(stream_ms: float, full_ms: float, encode_ms: float) -> Dict[str, float]:
    return dict(stream_over_full=stream_ms / full_ms, stream_over_encode=stream_ms / encode_ms)


def set_img_size(cfg, hw) -> None:
    """Override the test pipeline's ``UAVImageAug3D.final_size`` (both copies)."""
    pipes = [cfg.get('test_pipeline')]
    loader = cfg.get('test_dataloader')
    if loader:
        pipes.append(loader.dataset.get('pipeline'))
    for pipe in pipes:
        for t in pipe or []:
            if t.get('type') == 'UAVImageAug3D':
                t['final_size'] = tuple(hw)


def parse_args(argv: Optional[List[str]] = None):
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--config', default=CPU_CONFIG)
    p.add_argument('--threads', type=int, default=2)
    p.add_argument('--iters', type=int, default=20, help='timed key frames per figure')
    p.add_argument('--warmup', type=int, default=3)
    p.add_argument('--bf16', action='store_true',
                   help="torch.autocast('cpu', dtype=torch.bfloat16) around the model")
    p.add_argument('--key-every', type=int, default=6,
                   help='camera frames per key frame (30 fps camera, 5 Hz keys: 6)')
    p.add_argument('--e2e-frames', type=int, default=60, help='frames pushed end to end')
    p.add_argument('--fps', type=float, default=30.0, help='camera frame rate (stamps)')
    p.add_argument('--src-size', type=int, nargs=2, default=(1080, 1920), metavar=('H', 'W'),
                   help='raw camera frame size (the Azure Kinect colour camera)')
    p.add_argument('--img-size', type=int, nargs=2, metavar=('H', 'W'),
                   help="override the test pipeline's UAVImageAug3D final_size")
    p.add_argument('--hfov-deg', type=float, default=90.0, help='synthetic camera')
    p.add_argument('--distortion', type=float, nargs='+', default=(-0.05, 0.01, 0., 0., 0.),
                   help='synthetic camera distortion (k1 k2 p1 p2 k3)')
    p.add_argument('--radar-points', type=int, default=64, help='per key frame')
    p.add_argument('--jpeg-quality', type=int, default=90)
    p.add_argument('--converter-config', default=CONVERTER_CONFIG)
    p.add_argument('--cfg-options', nargs='+', default=[], help='key=value for the config')
    p.add_argument('--profile-head', type=int, default=0, metavar='N',
                   help="profile N key frames' head part (after the encode); 0: off")
    p.add_argument('--profile-rows', type=int, default=25, help='operator rows printed')
    return p.parse_args(argv)


def profile_head(inf, push, num: int, rows: int) -> str:
    """``torch.profiler`` table of ``num`` calls of the inferencer's head part on one
    captured key frame (the cache full)."""
    from torch.profiler import profile
    captured = []
    predict = inf._predict
    inf._predict = lambda *a: captured.append(a) or predict(*a)
    try:
        for _ in range(inf.cache_size):
            push(False)
        push(True)
    finally:
        del inf._predict                 # the class's method again
    predict(*captured[0])                # warm-up
    with profile(record_shapes=True) as prof:
        for _ in range(num):
            predict(*captured[0])
    return prof.key_averages(group_by_input_shape=True).table(
        sort_by='self_cpu_time_total', row_limit=rows, max_name_column_width=40,
        max_shapes_column_width=70)


def run_e2e(args, inf, jpegs: List[bytes], push) -> dict:
    """Every camera frame decoded and pushed (a fresh stream), every ``key_every``-th a key
    frame: total frames/s and per-stage medians (s)."""
    inf.reset()
    decode, key_push, other_push = [], [], []
    keys = 0
    t_start = time.perf_counter()
    for i in range(args.e2e_frames):
        t0 = time.perf_counter()
        img = cv2.imdecode(np.frombuffer(jpegs[i % len(jpegs)], np.uint8), cv2.IMREAD_COLOR)
        t1 = time.perf_counter()
        is_key = i % args.key_every == args.key_every - 1
        out = push(is_key, recording='e2e', img=img)
        decode.append(t1 - t0)
        (key_push if is_key else other_push).append(time.perf_counter() - t1)
        keys += out is not None
    total = time.perf_counter() - t_start
    return dict(e2e_keys=keys, e2e_fps=args.e2e_frames / total, decode_ms=median_ms(decode),
                key_push_ms=median_ms(key_push) if key_push else float('nan'),
                other_push_ms=median_ms(other_push) if other_push else float('nan'))


def main(argv: Optional[List[str]] = None) -> dict:
    args = parse_args(argv)
    import torch
    from mmdet3d.registry import MODELS
    from mmdet3d.structures import Det3DDataSample, LiDARInstance3DBoxes
    from mmengine.config import Config, DictAction
    from mmengine.registry import init_default_scope

    import srcf_uav  # noqa: F401  (registers the modules)
    from srcf_uav.apis import UAVStreamInferencer

    torch.set_num_threads(args.threads)
    cv2.setNumThreads(args.threads)
    cfg = Config.fromfile(args.config)
    if args.cfg_options:
        opts = argparse.ArgumentParser()
        opts.add_argument('o', nargs='+', action=DictAction)
        cfg.merge_from_dict(opts.parse_args(args.cfg_options).o)
    if args.img_size:
        set_img_size(cfg, args.img_size)
    conv = Config.fromfile(args.converter_config)
    stride = int(conv.history_stride)
    max_gap_s = (stride + float(conv.history_gap_tolerance)) / args.fps
    init_default_scope(cfg.get('default_scope', 'mmdet3d'))
    cfg.model.frame_cache_size = 0   # the full recompute encodes every frame of a sample
    model = MODELS.build(cfg.model).eval()
    inf = UAVStreamInferencer.from_config(cfg, model=model, max_gap_s=max_gap_s,
                                          history_stride=stride)
    T = inf.num_frames

    def amp():
        return torch.autocast('cpu', dtype=torch.bfloat16) if args.bf16 else nullcontext()

    # ---- inputs
    src_h, src_w = args.src_size
    K, l2i = camera(src_h, src_w, args.hfov_deg)
    dist = list(args.distortion)
    n_distinct = max(T * stride + 1, 8)
    jpegs = synthetic_jpegs(src_h, src_w, n_distinct, args.jpeg_quality)
    images = [cv2.imdecode(np.frombuffer(b, np.uint8), cv2.IMREAD_COLOR) for b in jpegs]
    rng = np.random.default_rng(1)
    n_pts = args.radar_points
    radar = np.c_[rng.uniform([-10, 2, 0], [10, 40, 8], size=(n_pts, 3)),
                  rng.uniform(-10, 5, n_pts), rng.uniform(-7, 7, n_pts),
                  np.zeros(n_pts)].astype(np.float32)
    dt = 1.0 / args.fps
    clock = dict(t=1.7e9, i=0)

    def push(is_key: bool, recording='bench', img=None):
        clock['t'] += dt
        clock['i'] += 1
        img = images[clock['i'] % n_distinct] if img is None else img
        return inf.push(img, clock['t'], l2i, recording=recording,
                        radar_points=radar if is_key else None, is_key=is_key, cam2img=K,
                        distortion=dist)

    # per-frame preprocessing time inside push (subtracted for the model part)
    pre_times: List[float] = []
    preprocess = inf.preprocess

    def timed_preprocess(*a, **kw):
        t0 = time.perf_counter()
        out = preprocess(*a, **kw)
        pre_times.append(time.perf_counter() - t0)
        return out
    inf.preprocess = timed_preprocess

    n = args.warmup + args.iters
    stream, stream_pre, full, encode = [], [], [], []
    with torch.no_grad(), amp():
        # the full recompute's input: T preprocessed frames (key first, history at the
        # stride), as the test pipeline + data_preprocessor give them
        frames = [inf.preprocess(images[i], l2i, K, dist)
                  for i in range(0, T * stride, stride)]
        imgs = torch.cat([f[0] for f in frames])[None]           # (1, V, 3, H, W)
        stamps = 1.7e9 - dt * stride * np.arange(T)
        meta = dict(lidar2img=np.stack([f[1] for f in frames]), img_timestamp=stamps,
                    img_shape=tuple(imgs.shape[-2:]), pad_shape=tuple(imgs.shape[-2:]),
                    num_views=T, num_frames=T, num_cams=1, box_type_3d=LiDARInstance3DBoxes)
        inputs = dict(imgs=imgs, points=[torch.from_numpy(radar[:, inf.radar_use_dim or
                                                                slice(None)])])
        one = imgs[:, 0]
        for _ in range(inf.cache_size):
            push(False)
        # the three measurements interleaved, so that a shared machine's load hits each alike
        for it in range(n):
            pre_times.clear()
            t0 = time.perf_counter()
            out = push(True)
            t1 = time.perf_counter()
            model.predict(inputs, [Det3DDataSample(metainfo=meta)])
            t2 = time.perf_counter()
            model._encode_images(one)
            t3 = time.perf_counter()
            assert out is not None
            if it >= args.warmup:
                stream.append(t1 - t0 - pre_times[0])
                stream_pre.append(pre_times[0])
                full.append(t2 - t1)
                encode.append(t3 - t2)

        # end to end: decode + preprocess + model for every camera frame
        calls = []
        enc = model._encode_images
        model._encode_images = lambda x: calls.append(1) or enc(x)
        try:
            e2e = run_e2e(args, inf, jpegs, push)
        finally:
            del model._encode_images     # the class's method again
        head_table = (profile_head(inf, push, args.profile_head, args.profile_rows)
                      if args.profile_head else None)

    res = dict(
        config=args.config, threads=args.threads, bf16=args.bf16, frames=T, stride=stride,
        input_hw=tuple(int(v) for v in imgs.shape[-2:]), src_hw=(src_h, src_w),
        stream_ms=median_ms(stream), stream_preprocess_ms=median_ms(stream_pre),
        full_ms=median_ms(full), encode_ms=median_ms(encode),
        min_ms=dict(stream=1e3 * min(stream), full=1e3 * min(full), encode=1e3 * min(encode)),
        e2e_frames=args.e2e_frames, e2e_encoder_calls=len(calls), key_every=args.key_every,
        **e2e)
    res.update(ratios(res['stream_ms'], res['full_ms'], res['encode_ms']))
    res['min_ratios'] = ratios(**{f'{k}_ms': v for k, v in res['min_ms'].items()})
    print(format_report(res, args.iters, args.warmup))
    if head_table:
        print(f'head part of {args.profile_head} key frames (times summed over them):')
        print(head_table)
    return res


def format_report(r: dict, iters: int, warmup: int) -> str:
    h, w = r['input_hw']
    sh, sw = r['src_hw']
    lines = [
        f'{osp.basename(r["config"])}: input {h}x{w} from {sw}x{sh} frames, '
        f'{r["frames"]} frames (stride {r["stride"]}), {r["threads"]} threads, '
        f'{"bf16 autocast" if r["bf16"] else "fp32"}, random weights',
        f'per key frame, median (min) of {iters} after {warmup} warm-up, interleaved (ms):',
        f'  streaming (1 frame backbone + neck + head)  {r["stream_ms"]:8.1f} '
        f'({r["min_ms"]["stream"]:.1f})',
        f'    + that frame\'s preprocessing (in push)    {r["stream_preprocess_ms"]:8.1f}',
        f'  full {r["frames"]}-frame recompute (model.predict)   {r["full_ms"]:8.1f} '
        f'({r["min_ms"]["full"]:.1f})',
        f'  one frame backbone + neck                   {r["encode_ms"]:8.1f} '
        f'({r["min_ms"]["encode"]:.1f})',
        f'ratio streaming / full: {r["stream_over_full"]:.3f} '
        f'(mins {r["min_ratios"]["stream_over_full"]:.3f}; target <= 0.35)',
        f'ratio streaming / one-frame backbone + neck: {r["stream_over_encode"]:.3f} '
        f'(mins {r["min_ratios"]["stream_over_encode"]:.3f}; target <= 1.2)',
        f'end to end, every frame pushed, key every {r["key_every"]}: {r["e2e_frames"]} '
        f'frames ({r["e2e_keys"]} keys) at {r["e2e_fps"]:.1f} frames/s; medians: JPEG '
        f'decode {r["decode_ms"]:.1f} ms, push {r["other_push_ms"]:.1f} ms (other), '
        f'{r["key_push_ms"]:.1f} ms (key); image encoder calls: {r["e2e_encoder_calls"]}',
    ]
    return '\n'.join(lines)


if __name__ == '__main__':
    main()
