"""Drawing of one sample: the key image with projected 3D boxes and a BEV with radar points.

``draw_uav_sample`` is a plain function on arrays (no open3d); ``UAVLocalVisualizer``
wraps it as an mmdet3d ``Det3DLocalVisualizer`` (registered in VISUALIZERS) whose
``add_datasample`` draws a ``Det3DDataSample`` (GT green, predictions red), for the
visualisation hook and for tools/browse_dataset.py. ``methods`` overlays several methods'
boxes in one BEV in distinct colours, as the paper's Fig. 6.
"""
from typing import Dict, Optional, Sequence, Tuple

import cv2
import numpy as np
import torch
from mmdet3d.registry import VISUALIZERS
from mmdet3d.structures import BaseInstance3DBoxes, LiDARInstance3DBoxes
from mmdet3d.visualization import Det3DLocalVisualizer

#: RGB colours: GT, single-method predictions, then Fig. 6's method palette
GT_COLOR = (0, 200, 0)
PRED_COLOR = (230, 0, 0)
METHOD_COLORS = ((255, 0, 255), (0, 90, 255), (255, 215, 0), (75, 0, 130),
                 (0, 200, 200), (255, 128, 0), (128, 128, 128))
#: the 12 edges of mmdet3d's box corner order, and the nose face (+x of the box)
BOX_EDGES = ((0, 1), (0, 3), (0, 4), (1, 2), (1, 5), (3, 2), (3, 7), (4, 5), (4, 7),
             (2, 6), (5, 6), (6, 7))
NOSE_DIAGONALS = ((4, 6), (5, 7))
BEV_CORNERS = (0, 3, 7, 4)   # bottom face in order around the box

DEFAULT_STYLE = dict(
    line_width=2, near_clip=0.1, bev_background=(24, 24, 24), grid_color=(60, 60, 60),
    grid_step=5.0, point_color=(200, 200, 200), moving_point_color=(0, 220, 255),
    moving_thr=0.5, point_radius=2, velocity_arrow_s=0.5, font_scale=0.5,
    origin_color=(255, 255, 255), origin_marker_size=12, origin_marker_thickness=2,
    arrow_tip_length=0.2, legend_margin=8)


def _as_corners(boxes) -> np.ndarray:
    """Boxes (LiDARInstance3DBoxes or (N, >=7) bottom-centred) -> (N, 8, 3) corners."""
    if boxes is None:
        return np.zeros((0, 8, 3))
    if not isinstance(boxes, BaseInstance3DBoxes):
        arr = np.asarray(boxes.cpu() if torch.is_tensor(boxes) else boxes, np.float32)
        arr = arr.reshape(-1, arr.shape[-1] if arr.size else 7)
        boxes = LiDARInstance3DBoxes(arr, box_dim=arr.shape[-1], origin=(0.5, 0.5, 0))
    return boxes.corners.detach().cpu().numpy().astype(np.float64)


def _velocities(boxes) -> Optional[np.ndarray]:
    """(N, 2) vx, vy if the boxes carry velocity."""
    if boxes is None:
        return None
    if isinstance(boxes, BaseInstance3DBoxes):
        return boxes.tensor[:, 7:9].detach().cpu().numpy() if boxes.box_dim >= 9 else None
    arr = np.asarray(boxes.cpu() if torch.is_tensor(boxes) else boxes, np.float64)
    return arr.reshape(-1, arr.shape[-1])[:, 7:9] if arr.size and arr.shape[-1] >= 9 else None


def _to_numpy(x) -> Optional[np.ndarray]:
    if x is None:
        return None
    if hasattr(x, 'tensor'):
        x = x.tensor
    if torch.is_tensor(x):
        x = x.detach().cpu().numpy()
    return np.asarray(x)


def draw_boxes_on_image(img: np.ndarray, lidar2img: np.ndarray, boxes, color,
                        style: dict) -> np.ndarray:
    """Draw projected 3D boxes in place; edges are clipped at the near plane.

    ``img``: (H, W, 3) uint8 RGB; ``lidar2img``: (4, 4).
    """
    corners = _as_corners(boxes)
    P = np.asarray(lidar2img, np.float64)
    lw = int(style['line_width'])
    for c in corners:
        hom = np.concatenate([c, np.ones((8, 1))], 1) @ P.T   # (8, 4): u d, v d, d, 1
        for i, j in BOX_EDGES + NOSE_DIAGONALS:
            a, b = hom[i], hom[j]
            near = style['near_clip']
            if a[2] < near and b[2] < near:
                continue
            if a[2] < near or b[2] < near:   # clip the segment at depth = near
                t = (near - a[2]) / (b[2] - a[2])
                p = a + t * (b - a)
                a, b = (p, b) if a[2] < near else (a, p)
            pa = (a[:2] / a[2]).round().astype(int)
            pb = (b[:2] / b[2]).round().astype(int)
            cv2.line(img, tuple(int(v) for v in pa), tuple(int(v) for v in pb), color, lw,
                     cv2.LINE_AA)
    return img


class BEVCanvas:
    """Top view of the platform frame: x east to the right, y north up.

    ``bev_range``: (x_min, y_min, x_max, y_max) metres; ``resolution``: metres / pixel.
    """

    def __init__(self, bev_range: Sequence[float], resolution: float, style: dict):
        self.x0, self.y0, self.x1, self.y1 = [float(v) for v in bev_range]
        self.res = float(resolution)
        self.style = style
        w = int(round((self.x1 - self.x0) / self.res))
        h = int(round((self.y1 - self.y0) / self.res))
        self.img = np.empty((h, w, 3), np.uint8)
        self.img[:] = style['bev_background']
        self._grid()

    def to_px(self, xy: np.ndarray) -> np.ndarray:
        """(N, 2) metres -> (N, 2) float pixels (col, row)."""
        xy = np.asarray(xy, np.float64).reshape(-1, 2)
        return np.stack([(xy[:, 0] - self.x0) / self.res, (self.y1 - xy[:, 1]) / self.res], 1)

    def _grid(self):
        step = self.style['grid_step']
        for x in np.arange(np.ceil(self.x0 / step) * step, self.x1 + 1e-9, step):
            c = int(round((x - self.x0) / self.res))
            cv2.line(self.img, (c, 0), (c, self.img.shape[0] - 1), self.style['grid_color'], 1)
        for y in np.arange(np.ceil(self.y0 / step) * step, self.y1 + 1e-9, step):
            r = int(round((self.y1 - y) / self.res))
            cv2.line(self.img, (0, r), (self.img.shape[1] - 1, r), self.style['grid_color'], 1)
        o = self.to_px([[0.0, 0.0]])[0].round().astype(int)
        cv2.drawMarker(self.img, tuple(int(v) for v in o), self.style['origin_color'],
                       cv2.MARKER_TRIANGLE_UP, self.style['origin_marker_size'],
                       self.style['origin_marker_thickness'])

    def points(self, pts: Optional[np.ndarray], v_r_dim: Optional[int] = 4):
        """``pts``: (N, >=3) x, y, z, ...; coloured by |v_r| (channel ``v_r_dim``)."""
        if pts is None or len(pts) == 0:
            return
        px = self.to_px(pts[:, :2]).round().astype(int)
        moving = (np.abs(pts[:, v_r_dim]) > self.style['moving_thr']
                  if v_r_dim is not None and pts.shape[1] > v_r_dim
                  else np.zeros(len(pts), bool))
        for (c, r), m in zip(px, moving):
            color = self.style['moving_point_color'] if m else self.style['point_color']
            cv2.circle(self.img, (int(c), int(r)), self.style['point_radius'], color, -1,
                       cv2.LINE_AA)

    def boxes(self, boxes, color):
        corners = _as_corners(boxes)
        vel = _velocities(boxes)
        lw = int(self.style['line_width'])
        for k, c in enumerate(corners):
            poly = self.to_px(c[list(BEV_CORNERS), :2])
            cv2.polylines(self.img, [poly.round().astype(np.int32)], True, color, lw,
                          cv2.LINE_AA)
            centre = c[:, :2].mean(0)
            nose = c[[4, 7], :2].mean(0)
            a, b = self.to_px(np.stack([centre, nose])).round().astype(int)
            cv2.line(self.img, tuple(int(v) for v in a), tuple(int(v) for v in b), color, lw,
                     cv2.LINE_AA)
            if vel is not None and self.style['velocity_arrow_s'] > 0:
                tip = centre + vel[k] * self.style['velocity_arrow_s']
                a, b = self.to_px(np.stack([centre, tip])).round().astype(int)
                cv2.arrowedLine(self.img, tuple(int(v) for v in a), tuple(int(v) for v in b),
                                color, 1, cv2.LINE_AA,
                                tipLength=self.style['arrow_tip_length'])

    def legend(self, entries: Sequence[Tuple[str, tuple]]):
        m = self.style['legend_margin']
        fs = self.style['font_scale']
        y = m
        for name, color in entries:
            (tw, th), _ = cv2.getTextSize(name, cv2.FONT_HERSHEY_SIMPLEX, fs, 1)
            y += th + m // 2
            cv2.rectangle(self.img, (m, y - th), (m + th, y), color, -1)
            cv2.putText(self.img, name, (2 * m + th, y), cv2.FONT_HERSHEY_SIMPLEX, fs,
                        color, 1, cv2.LINE_AA)


def draw_uav_sample(img: Optional[np.ndarray],
                    lidar2img: Optional[np.ndarray],
                    gt_boxes=None,
                    pred_boxes=None,
                    radar_points=None,
                    bev_range: Sequence[float] = (-20.0, 0.0, 20.0, 40.0),
                    bev_resolution: float = 0.05,
                    methods: Optional[Dict[str, object]] = None,
                    method_colors: Optional[Dict[str, tuple]] = None,
                    style: Optional[dict] = None,
                    v_r_dim: Optional[int] = 4,
                    image_methods: Optional[Sequence[str]] = None
                    ) -> Tuple[Optional[np.ndarray], np.ndarray]:
    """Draw the key image with projected boxes and the BEV.

    Args:
        img: (H, W, 3) uint8 RGB key image (not modified) or None (then no image panel).
        lidar2img: (4, 4) platform -> pixel projection of ``img``.
        gt_boxes, pred_boxes: LiDARInstance3DBoxes or (N, 7 / 9) arrays (bottom centre).
        radar_points: (N, >=3) array / mmdet3d points / tensor, platform frame.
        bev_range: (x_min, y_min, x_max, y_max) metres; bev_resolution: metres per pixel.
        methods: name -> boxes, drawn in ``method_colors`` (default: Fig. 6's palette) in
            both panels, with a legend in the BEV (the Fig. 6 comparison).
        style: overrides of ``DEFAULT_STYLE``.
        v_r_dim: channel of the radial velocity in ``radar_points`` (colouring).
        image_methods: the names of ``methods`` also drawn on the image (None: all of
            them; the BEV always has every method), e.g. only the main method on the key
            image of a Fig. 5 / Fig. 6 figure.

    Returns:
        (image (H, W, 3) uint8 RGB or None, bev (H_bev, W_bev, 3) uint8 RGB).
    """
    st = dict(DEFAULT_STYLE, **(style or {}))
    layers = [('GT', gt_boxes, GT_COLOR)] if gt_boxes is not None else []
    if pred_boxes is not None:
        layers.append(('pred', pred_boxes, PRED_COLOR))
    on_image = {name for name, _, _ in layers}
    for k, (name, boxes) in enumerate((methods or {}).items()):
        color = (method_colors or {}).get(name, METHOD_COLORS[k % len(METHOD_COLORS)])
        layers.append((name, boxes, tuple(color)))
        if image_methods is None or name in image_methods:
            on_image.add(name)
    out_img = None
    if img is not None:
        out_img = np.ascontiguousarray(np.asarray(img, np.uint8)[..., :3]).copy()
        if lidar2img is not None:
            for name, boxes, color in layers:
                if name in on_image:
                    draw_boxes_on_image(out_img, lidar2img, boxes, color, st)
    bev = BEVCanvas(bev_range, bev_resolution, st)
    bev.points(_to_numpy(radar_points), v_r_dim)
    for _, boxes, color in layers:
        bev.boxes(boxes, color)
    if methods:
        bev.legend([(name, color) for name, _, color in layers])
    return out_img, bev.img


def stack_panels(img: Optional[np.ndarray], bev: np.ndarray) -> np.ndarray:
    """Image on top of the BEV (scaled to the image width): (H, W, 3) uint8."""
    if img is None:
        return bev
    h = int(round(bev.shape[0] * img.shape[1] / bev.shape[1]))
    return np.concatenate([img, cv2.resize(bev, (img.shape[1], h),
                                           interpolation=cv2.INTER_AREA)], 0)


def write_png(path: str, rgb: np.ndarray):
    """Write (H, W, 3) uint8 RGB as PNG (creating folders)."""
    import os
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    if not cv2.imwrite(str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)):
        raise OSError(f'could not write {path}')


@VISUALIZERS.register_module()
class UAVLocalVisualizer(Det3DLocalVisualizer):
    """Det3DLocalVisualizer for srcf-uav samples (image + BEV panels, cv2-drawn, no open3d).

    Args:
        bev_range (tuple): (x_min, y_min, x_max, y_max) metres of the BEV panel.
        bev_resolution (float): metres per BEV pixel.
        img_bgr (bool): images in ``data_input`` are BGR (as loaded by mmcv / cv2).
        style (dict | None): drawing overrides of ``DEFAULT_STYLE``.
        Other args: see ``Det3DLocalVisualizer``.
    """

    def __init__(self, name: str = 'visualizer',
                 bev_range: Sequence[float] = (-20.0, 0.0, 20.0, 40.0),
                 bev_resolution: float = 0.05, img_bgr: bool = True,
                 style: Optional[dict] = None, **kwargs):
        super().__init__(name=name, **kwargs)
        self.bev_range = tuple(bev_range)
        self.bev_resolution = bev_resolution
        self.img_bgr = img_bgr
        self.style = dict(style or {})

    def draw_uav_sample(self, img, lidar2img, gt_boxes=None, pred_boxes=None,
                        radar_points=None, methods=None, **kwargs):
        """``draw_uav_sample`` with this visualiser's range, resolution and style."""
        kwargs.setdefault('bev_range', self.bev_range)
        kwargs.setdefault('bev_resolution', self.bev_resolution)
        kwargs.setdefault('style', self.style)
        return draw_uav_sample(img, lidar2img, gt_boxes, pred_boxes, radar_points,
                               methods=methods, **kwargs)

    def key_image(self, data_input: dict) -> Optional[np.ndarray]:
        imgs = data_input.get('img')
        if imgs is None:
            return None
        if isinstance(imgs, (list, tuple)):
            key = imgs[0]
        else:
            key = imgs[0] if imgs.ndim == 4 else imgs
        key = _to_numpy(key)
        if key.ndim == 3 and key.shape[0] in (1, 3) and key.shape[-1] not in (1, 3):
            key = key.transpose(1, 2, 0)   # (C, H, W) tensor -> (H, W, C)
        key = np.clip(key, 0, 255).astype(np.uint8)
        if key.shape[-1] == 1:
            key = np.repeat(key, 3, -1)
        return key[..., ::-1].copy() if self.img_bgr else key.copy()

    def add_datasample(self, name: str, data_input: dict, data_sample=None,
                       draw_gt: bool = True, draw_pred: bool = True, show: bool = False,
                       wait_time: float = 0, out_file: Optional[str] = None,
                       pred_score_thr: float = 0.3, step: int = 0, **kwargs) -> np.ndarray:
        """Draw ``data_input`` (``img``: key image first, ``points``) with the sample's GT
        and predictions; write ``out_file`` (PNG) or send to the vis backends.

        Returns the (H, W, 3) uint8 RGB figure (image panel above the BEV).
        """
        meta = data_sample.metainfo if data_sample is not None else {}
        lidar2img = meta.get('lidar2img')
        if lidar2img is not None:
            lidar2img = np.asarray(lidar2img)
            lidar2img = lidar2img[0] if lidar2img.ndim == 3 else lidar2img
        gt = pred = None
        if draw_gt and data_sample is not None and 'gt_instances_3d' in data_sample:
            gt = data_sample.gt_instances_3d.get('bboxes_3d')
        if draw_pred and data_sample is not None and 'pred_instances_3d' in data_sample:
            p = data_sample.pred_instances_3d
            if 'bboxes_3d' in p:
                keep = (p.scores_3d >= pred_score_thr) if 'scores_3d' in p else None
                pred = p.bboxes_3d[keep] if keep is not None else p.bboxes_3d
        img, bev = self.draw_uav_sample(self.key_image(data_input), lidar2img, gt, pred,
                                        data_input.get('points'))
        fig = stack_panels(img, bev)
        self.set_image(fig)
        if show:
            self.show(fig, win_name=name, wait_time=wait_time)
        if out_file is not None:
            write_png(out_file, fig)
        else:
            self.add_image(name, fig, step)
        return fig


def build_uav_visualizer(cfg, name: str) -> 'UAVLocalVisualizer':
    """A ``UAVLocalVisualizer`` from the config's ``visualizer`` (its range, resolution and
    style; a default one if the config has another type), without backends, under the
    unique instance ``name`` (mmengine keeps visualizers by name)."""
    import copy
    vis_cfg = copy.deepcopy(cfg.get('visualizer', None) or {})
    if vis_cfg.get('type') != 'UAVLocalVisualizer':
        vis_cfg = dict(type='UAVLocalVisualizer')
    vis_cfg['name'] = name
    vis_cfg.pop('vis_backends', None)
    return VISUALIZERS.build(vis_cfg)
