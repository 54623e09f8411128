"""Rays from 2D proposal centres (paper eqs. 1-4) and projections."""
import math

import numpy as np
import pytest
import torch

from srcf_uav.models.ray_utils import (camera_from_cam2img, camera_from_lidar2img,
                                       camera_to_world_dir, clip_rays_to_range, in_image,
                                       inverse_3x3, key_lidar2img, linspace_depths,
                                       pixel_to_camera_dir,
                                       pixels_to_rays, project_points, rays_from_lidar2img,
                                       sample_ray_points)


def make_camera(pitch_deg=30.0, yaw_deg=12.0, centre=(1.0, -2.0, 1.5),
                K=((812.0, 0.0, 960.5), (0.0, 798.0, 541.25), (0.0, 0.0, 1.0)),
                scale=0.45, crop=(37.0, 61.0), flip_width=None):
    """cam2img (4, 4) after an augmentation (scale, crop, optional flip), lidar2cam, R, C.

    The camera looks north (+y) pitched up by ``pitch_deg`` and turned by ``yaw_deg``.
    """
    R0 = np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]])  # cam x->east, y->down, z->north
    p, y = math.radians(pitch_deg), math.radians(yaw_deg)
    Rx = np.array([[1, 0, 0], [0, math.cos(p), -math.sin(p)], [0, math.sin(p), math.cos(p)]])
    Rz = np.array([[math.cos(y), -math.sin(y), 0], [math.sin(y), math.cos(y), 0], [0, 0, 1]])
    R = Rz @ Rx @ R0  # camera -> platform
    C = np.asarray(centre)
    l2c = np.eye(4)
    l2c[:3, :3] = R.T
    l2c[:3, 3] = -R.T @ C
    K4 = np.eye(4)
    K4[:3, :3] = np.asarray(K)
    A = np.array([[scale, 0, -crop[0]], [0, scale, -crop[1]], [0, 0, 1.0]])
    if flip_width is not None:
        A = np.array([[-1.0, 0, flip_width - 1], [0, 1, 0], [0, 0, 1]]) @ A
    A4 = np.eye(4)
    A4[:2, :2] = A[:2, :2]
    A4[:2, 2] = A[:2, 2]
    cam2img = A4 @ K4
    return cam2img, l2c, R, C


PIXELS = torch.tensor([[10.0, 20.0], [400.3, 200.7], [0.0, 0.0], [831.5, 319.5],
                       [123.456, 301.0]], dtype=torch.float64)
DEPTHS = torch.tensor([0.5, 2.0, 7.3, 25.0, 80.0], dtype=torch.float64)


@pytest.mark.parametrize('flip', [False, True])
def test_ray_projects_back_onto_pixel(flip):
    cam2img, l2c, _, _ = make_camera(flip_width=832 if flip else None)
    lidar2img = torch.from_numpy(cam2img @ l2c)
    K, R, C = camera_from_lidar2img(lidar2img)
    origins, dirs = pixels_to_rays(PIXELS, K, R, C)
    pts = sample_ray_points(origins, dirs, DEPTHS)  # (N, D, 3)
    assert pts.shape == (5, 5, 3)
    uv, depth = project_points(pts.reshape(-1, 3), lidar2img)
    err = (uv - PIXELS.repeat_interleave(len(DEPTHS), 0)).abs().max()
    assert err < 1e-3, err
    torch.testing.assert_close(depth, DEPTHS.repeat(len(PIXELS)), atol=1e-9, rtol=0)


def test_inverse_3x3_by_hand_and_batched():
    m = torch.tensor([[2.0, 0.0, 1.0], [0.0, 4.0, 0.0], [0.0, 0.0, 0.5]], dtype=torch.float64)
    # upper triangular: the inverse by hand
    want = torch.tensor([[0.5, 0.0, -1.0], [0.0, 0.25, 0.0], [0.0, 0.0, 2.0]],
                        dtype=torch.float64)
    torch.testing.assert_close(inverse_3x3(m), want)
    batch = torch.randn(5, 2, 3, 3, dtype=torch.float64) + 3 * torch.eye(3)
    torch.testing.assert_close(inverse_3x3(batch), torch.linalg.inv(batch))


@pytest.mark.parametrize('flip', [False, True])
@pytest.mark.parametrize('matrix_scale', [1.0, 2.5])
def test_rays_from_lidar2img_match_the_decomposition(flip, matrix_scale):
    """Same origins and directions as the RQ path, for a flipped image and for a lidar2img
    scaled as a whole (a homogeneous matrix: the depth stays metric)."""
    cam2img, l2c, _, C_true = make_camera(flip_width=832 if flip else None)
    lidar2img = torch.from_numpy(cam2img @ l2c)
    o_ref, d_ref = pixels_to_rays(PIXELS, *camera_from_lidar2img(lidar2img))
    origins, dirs = rays_from_lidar2img(PIXELS, lidar2img * matrix_scale)
    torch.testing.assert_close(origins, o_ref, atol=1e-9, rtol=0)
    torch.testing.assert_close(dirs, d_ref, atol=1e-9, rtol=1e-9)
    torch.testing.assert_close(origins[0], torch.from_numpy(C_true), atol=1e-9, rtol=0)
    # batched over cameras
    two = torch.stack([lidar2img, lidar2img * 2])
    o2, d2 = rays_from_lidar2img(PIXELS.expand(2, -1, -1), two)
    torch.testing.assert_close(d2[1], d_ref, atol=1e-9, rtol=1e-9)


def test_ray_projects_back_float32():
    cam2img, l2c, _, _ = make_camera()
    lidar2img = torch.from_numpy(cam2img @ l2c).float()
    K, R, C = camera_from_lidar2img(lidar2img)
    origins, dirs = pixels_to_rays(PIXELS.float(), K, R, C)
    pts = sample_ray_points(origins, dirs, DEPTHS.float())
    uv, _ = project_points(pts.reshape(-1, 3), lidar2img)
    err = (uv - PIXELS.float().repeat_interleave(len(DEPTHS), 0)).abs().max()
    assert err < 1e-2, err


@pytest.mark.parametrize('flip', [False, True])
def test_decomposition_recovers_k_r_c(flip):
    cam2img, l2c, R_true, C_true = make_camera(flip_width=832 if flip else None)
    K, R, C = camera_from_lidar2img(torch.from_numpy(cam2img @ l2c))
    torch.testing.assert_close(K, torch.from_numpy(cam2img[:3, :3]), atol=1e-8, rtol=1e-9)
    torch.testing.assert_close(R, torch.from_numpy(R_true), atol=1e-9, rtol=0)
    torch.testing.assert_close(C, torch.from_numpy(C_true), atol=1e-9, rtol=0)
    assert abs(torch.det(R).item() - 1) < 1e-9
    if flip:
        assert K[0, 0] < 0
    # the cam2img / lidar2cam route gives the same camera
    K2, R2, C2 = camera_from_cam2img(torch.from_numpy(cam2img), torch.from_numpy(l2c))
    torch.testing.assert_close(K2, K, atol=1e-8, rtol=1e-9)
    torch.testing.assert_close(R2, R, atol=1e-9, rtol=0)
    torch.testing.assert_close(C2, C, atol=1e-9, rtol=0)


def test_eqs_2_to_4_by_hand():
    K = torch.tensor([[500.0, 0, 320], [0, 400.0, 240], [0, 0, 1]], dtype=torch.float64)
    uv = torch.tensor([[320.0, 240.0], [820.0, 40.0]], dtype=torch.float64)
    d_cam = pixel_to_camera_dir(uv, K)
    torch.testing.assert_close(d_cam, torch.tensor([[0.0, 0, 1], [1.0, -0.5, 1]],
                                                   dtype=torch.float64))
    _, _, R, C = make_camera(pitch_deg=30.0, yaw_deg=0.0)
    R = torch.from_numpy(R)
    d_world = camera_to_world_dir(d_cam, R)
    # the optical axis of a north-looking camera pitched up by 30 degrees
    s, c = math.sin(math.radians(30)), math.cos(math.radians(30))
    torch.testing.assert_close(d_world[0], torch.tensor([0.0, c, s], dtype=torch.float64))
    # x_n = 1 -> one unit east; y_n = -0.5 (up in the image) -> half the "up" axis
    up = torch.tensor([0.0, -s, c], dtype=torch.float64)
    torch.testing.assert_close(d_world[1], torch.tensor([1.0, c, s], dtype=torch.float64)
                               + 0.5 * up)
    o, d = pixels_to_rays(uv, K, R, torch.from_numpy(C))
    torch.testing.assert_close(o, torch.from_numpy(C).expand(2, 3))


def test_batched_rays():
    cams = [make_camera(pitch_deg=p, yaw_deg=y) for p, y in ((0, 0), (30, -20))]
    l2i = torch.stack([torch.from_numpy(c @ l) for c, l, _, _ in cams])  # (2, 4, 4)
    K, R, C = camera_from_lidar2img(l2i)
    assert K.shape == (2, 3, 3) and C.shape == (2, 3)
    uv = PIXELS.unsqueeze(0).expand(2, -1, -1)
    o, d = pixels_to_rays(uv, K, R, C)
    pts = sample_ray_points(o, d, DEPTHS)  # (2, N, D, 3)
    proj, _ = project_points(pts.reshape(2, -1, 3), l2i)
    assert (proj - uv.repeat_interleave(len(DEPTHS), 1)).abs().max() < 1e-3


def test_linspace_depths():
    torch.testing.assert_close(linspace_depths(2, 10, 5), torch.tensor([2.0, 4, 6, 8, 10]))
    torch.testing.assert_close(linspace_depths(2, 10, 1), torch.tensor([6.0]))


def test_clip_rays_to_range():
    pcr = (-10.0, 0.0, -2.0, 10.0, 40.0, 8.0)
    o = torch.tensor([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, -5.0, 0.0], [0.0, 0.0, 0.0]])
    d = torch.tensor([[0.0, 1.0, 0.0],   # north, leaves at y = 40
                      [0.0, 1.0, 1.0],   # 45 degrees up, leaves at z = 8 (t = 8)
                      [0.0, -1.0, 0.0],  # away from the box: miss
                      [1.0, 1.0, 0.0]])  # leaves at x = 10 (t = 10)
    near, far, hit = clip_rays_to_range(o, d, 1.0, 100.0, pcr)
    torch.testing.assert_close(hit, torch.tensor([True, True, False, True]))
    torch.testing.assert_close(near, torch.tensor([1.0, 1.0, 1.0, 1.0]))
    torch.testing.assert_close(far, torch.tensor([40.0, 8.0, 100.0, 10.0]))
    # xy only: the z bound is ignored
    _, far_xy, _ = clip_rays_to_range(o, d, 1.0, 100.0, pcr, dims=(0, 1))
    assert far_xy[1] == 40.0


def test_in_image():
    uv = torch.tensor([[0.0, 0.0], [831.9, 319.9], [832.0, 10.0], [10.0, -0.1], [5.0, 5.0]])
    depth = torch.tensor([1.0, 1.0, 1.0, 1.0, -1.0])
    torch.testing.assert_close(in_image(uv, depth, (320, 832)),
                               torch.tensor([True, True, False, False, False]))


@pytest.mark.parametrize('form', ['tensor', 'array', 'list_of_tensors', 'single'])
def test_key_lidar2img_takes_the_first_view_of_every_form(form):
    views = torch.arange(3 * 16, dtype=torch.float32).reshape(3, 4, 4)
    value = dict(tensor=views, array=views.numpy(), list_of_tensors=list(views),
                 single=views[0])[form]
    out = key_lidar2img(dict(lidar2img=value))
    assert out.dtype == torch.float64 and out.shape == (4, 4)
    torch.testing.assert_close(out, views[0].double())
    assert key_lidar2img(dict(lidar2img=value), dtype=torch.float32).dtype == torch.float32


def test_key_lidar2img_names_the_missing_key():
    with pytest.raises(KeyError, match='lidar2img'):
        key_lidar2img(dict(img_shape=(4, 4)))
