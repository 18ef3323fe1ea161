"""Tests of the synthetic-benchmark renderer (eetorch.synth.render, eetorch.synth.scene)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import torch

from eetorch.camera import Camera
from eetorch.synth import (
    PART_IDS,
    Body3D,
    Material,
    capsules_from_skeleton,
    default_materials,
    illumination_gain,
    make_background,
    ray_capsule_intersect,
    ray_ellipsoid_intersect,
    render_frame,
    render_layers,
)

W, H, F = 320, 240, 300.0
K = np.array([[F, 0.0, 160.0], [0.0, F, 120.0], [0.0, 0.0, 1.0]])
GREY = {0: Material((128, 128, 128)), 1: Material((90, 160, 60)), 2: Material((200, 40, 40))}


def eye_camera(dist=None) -> Camera:
    """Camera at the world origin looking along +z (R = I, t = 0)."""
    return Camera.from_arrays(K, np.eye(3), np.zeros(3), dist, (W, H), dtype=torch.float64)


def seq_camera() -> Camera:
    """The sequence-format example camera (3 m in front of the origin, 1.2 m high)."""
    R = [[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]
    return Camera.from_arrays(K, R, [0.0, 1.2, 3.0], None, (W, H), dtype=torch.float64)


def cam_np(cam: Camera):
    return (cam.K.numpy(), cam.R.numpy(), cam.t.numpy(), cam.dist.numpy())


def sphere(c, r, part=0) -> Body3D:
    c = np.asarray(c, dtype=float)[None]
    return Body3D(c, c, np.array([r]), np.array([part]))


def flat_bg(value=77) -> np.ndarray:
    return np.full((H, W, 3), value, dtype=np.uint8)


def conic_area(c: np.ndarray, r: float) -> float:
    """Projected area (px^2) of a sphere (camera coordinates c, radius r) under K.

    The silhouette cone is x^T Q x >= 0 with Q = c c^T - (|c|^2 - r^2) I; in pixels the ellipse
    [u, 1] A [u, 1]^T <= 0 with A = -K^-T Q K^-1 has area pi * (-k) / sqrt(det A2), where A2 is
    the upper-left block, and k = A33 - b^T A2^-1 b.
    """
    Q = np.outer(c, c) - (c @ c - r * r) * np.eye(3)
    Ki = np.linalg.inv(K)
    A = -Ki.T @ Q @ Ki
    A2, bb, c0 = A[:2, :2], A[:2, 2], A[2, 2]
    k = c0 - bb @ np.linalg.solve(A2, bb)
    return float(np.pi * -k / np.sqrt(np.linalg.det(A2)))


def sphere_points(c, r, n=3000) -> np.ndarray:
    """Fibonacci-lattice points on a sphere surface (n, 3)."""
    i = np.arange(n) + 0.5
    z = 1 - 2 * i / n
    phi = np.pi * (1 + 5**0.5) * i
    s = np.sqrt(1 - z * z)
    return np.asarray(c) + r * np.stack([s * np.cos(phi), s * np.sin(phi), z], -1)


def hull_distance(points3d: np.ndarray, cam: Camera, pix: np.ndarray) -> np.ndarray:
    """Signed distance (px, positive inside) of pixels ``(n, 2)`` to the convex hull of the
    projections (cv2.projectPoints) of world points."""
    Kc, R, t, dist = cam_np(cam)
    uv, _ = cv2.projectPoints(points3d, cv2.Rodrigues(R)[0], t, Kc, dist)
    hull = cv2.convexHull(uv.reshape(-1, 2).astype(np.float32))
    return np.array([cv2.pointPolygonTest(hull, (float(u), float(v)), True) for u, v in pix])


def all_pixels() -> np.ndarray:
    v, u = np.mgrid[0:H, 0:W]
    return np.stack([u.ravel(), v.ravel()], -1)


# ----------------------------------------------------------------------------- (1) area


@pytest.mark.parametrize(
    ("c", "r"), [((0.0, 0.0, 2.0), 0.2), ((0.5, 0.3, 2.5), 0.25), ((-0.4, 0.2, 1.5), 0.1)]
)
def test_sphere_silhouette_area_matches_analytic(c, r):
    _, labels, _ = render_layers(sphere(c, r), eye_camera(), flat_bg(), GREY)
    area = np.count_nonzero(labels == 0)
    expected = conic_area(np.asarray(c), r)
    if c[0] == 0 and c[1] == 0:  # on the optical axis: a disc of radius f r / sqrt(Z^2 - r^2)
        assert expected == pytest.approx(np.pi * (F * r / np.sqrt(c[2] ** 2 - r * r)) ** 2)
    assert area == pytest.approx(expected, rel=0.02)


# ----------------------------------------------------------------------------- (2) capsule


def test_capsule_silhouette_within_projected_geometry():
    cam = seq_camera()
    a, b, r = np.array([-0.35, 0.1, 1.5]), np.array([0.3, -0.3, 0.9]), 0.08
    body = Body3D(a[None], b[None], [r], [1])
    _, labels, _ = render_layers(body, cam, flat_bg(), GREY)
    # A capsule is the convex hull of its end spheres, so is its projection.
    pts = np.concatenate([sphere_points(a, r), sphere_points(b, r)])
    pix = all_pixels()
    d = hull_distance(pts, cam, pix)
    lab = labels.ravel() == 1
    assert lab.sum() > 500
    assert d[lab].min() > -0.3  # every labelled pixel lies inside the projection
    assert np.all(lab[d > 0.3])  # and the projection is filled
    Kc, R, t, dist = cam_np(cam)
    uv, _ = cv2.projectPoints(np.stack([a, b]), cv2.Rodrigues(R)[0], t, Kc, dist)
    for u, v in np.rint(uv.reshape(-1, 2)).astype(int):
        assert labels[v, u] == 1


def test_distorted_camera_sphere_within_distorted_projection():
    cam = eye_camera(dist=[-0.25, 0.08, 0.001, -0.002, 0.0])
    c, r = np.array([0.45, -0.3, 2.0]), 0.15
    _, labels, _ = render_layers(sphere(c, r, 2), cam, flat_bg(), GREY)
    d = hull_distance(sphere_points(c, r), cam, all_pixels())
    lab = labels.ravel() == 2
    assert d[lab].min() > -0.3
    assert np.all(lab[d > 0.3])
    uv, _ = cv2.projectPoints(c[None], np.zeros(3), np.zeros(3), K, cam.dist.numpy())
    u, v = np.rint(uv.ravel()).astype(int)
    assert labels[v, u] == 2


# ----------------------------------------------------------------------------- (3) z-buffer


def test_zbuffer_nearer_primitive_wins_and_depth_is_exact():
    cam = eye_camera()
    far_c, far_r = np.array([0.0, 0.0, 3.0]), 0.4
    near_c, near_r = np.array([0.15, 0.05, 2.0]), 0.15
    _, l_far, _ = render_layers(sphere(far_c, far_r, 0), cam, flat_bg(), GREY)
    _, l_near, _ = render_layers(sphere(near_c, near_r, 1), cam, flat_bg(), GREY)
    # near sphere first in the list, far sphere last: order must not matter
    both = Body3D(np.stack([near_c, far_c]), np.stack([near_c, far_c]), [near_r, far_r], [1, 0])
    _, labels, depth = render_layers(both, cam, flat_bg(), GREY)
    overlap = (l_far == 0) & (l_near == 1)
    assert overlap.sum() > 200
    assert np.all(labels[l_near == 1] == 1)
    assert np.all(labels[(l_far == 0) & (l_near != 1)] == 0)
    assert np.all(labels[(l_far != 0) & (l_near != 1)] == -1)
    assert np.all(np.isinf(depth[labels == -1]))
    # Centre pixel (the principal ray): ray-sphere distance Z - r.
    assert depth[120, 160] == pytest.approx(far_c[2] - far_r, abs=1e-9)
    # Every hit lies on the surface of the sphere it is labelled with.
    v, u = np.nonzero(labels >= 0)
    p = depth[v, u][:, None] * np.stack([(u - 160) / F, (v - 120) / F, np.ones_like(u)], -1)
    c = np.where((labels[v, u] == 1)[:, None], near_c, far_c)
    rr = np.where(labels[v, u] == 1, near_r, far_r)
    np.testing.assert_allclose(np.linalg.norm(p - c, axis=-1), rr, atol=1e-9)


# ----------------------------------------------------------------------------- (4) background


def test_background_exact_without_noise_and_noise_statistics():
    cam = seq_camera()
    bg = make_background(W, H, seed=3)
    body = Body3D([[0.0, 0.0, 0.6]], [[0.0, 0.0, 1.4]], [0.15], [0])
    res = render_frame(body, cam, bg, GREY, rng=None, noise_sigma=0.0)
    assert res.image.dtype == np.uint8 and res.image.shape == (H, W, 3)
    assert res.labels.shape == (H, W) and res.depth.shape == (H, W)
    back = res.labels == -1
    assert 0 < np.count_nonzero(~back) < back.size
    np.testing.assert_array_equal(res.image[back], bg[back])
    assert np.any(res.image[~back] != bg[~back])

    noisy = render_frame(body, cam, bg, GREY, np.random.default_rng(0), noise_sigma=3.0)
    diff = noisy.image[back].astype(float) - bg[back]
    assert abs(diff.mean()) < 0.05
    assert diff.std() == pytest.approx(3.0, rel=0.05)


def test_gain_scales_whole_frame():
    cam = seq_camera()
    bg = make_background(W, H, seed=1)
    body = Body3D([[0.0, 0.0, 0.6]], [[0.0, 0.0, 1.4]], [0.15], [0])
    clean, _, _ = render_layers(body, cam, bg, GREY)
    res = render_frame(body, cam, bg, GREY, None, noise_sigma=0.0, gain=0.9)
    np.testing.assert_array_equal(res.image, np.clip(np.rint(0.9 * clean), 0, 255))
    g = illumination_gain(np.arange(300), amplitude=0.05, period=100.0)
    assert g.min() == pytest.approx(0.95, abs=1e-3) and g.max() == pytest.approx(1.05, abs=1e-3)
    assert illumination_gain(0) == 1.0 and illumination_gain(100, period=100.0) == pytest.approx(1)


# ----------------------------------------------------------------------------- (5) determinism


def person() -> Body3D:
    pts = {
        "pelvis": (0, 0, 0.95),
        "thorax": (0, 0, 1.42),
        "neck": (0, 0, 1.55),
        "l_shoulder": (0.18, 0, 1.42),
        "l_elbow": (0.3, -0.15, 1.25),
        "l_wrist": (0.2, -0.35, 1.3),
        "r_shoulder": (-0.18, 0, 1.42),
        "r_elbow": (-0.22, 0, 1.14),
        "r_wrist": (-0.24, -0.02, 0.89),
        "l_hip": (0.09, 0, 0.95),
        "l_knee": (0.1, 0, 0.5),
    }
    segs = [
        ("pelvis", "thorax", 0.13, "torso"),
        ("thorax", "neck", 0.05, "neck"),
        ("l_shoulder", "l_elbow", 0.05, "l_upper_arm"),
        ("l_elbow", "l_wrist", 0.04, "l_forearm"),
        ("r_shoulder", "r_elbow", 0.05, "r_upper_arm"),
        ("r_elbow", "r_wrist", 0.04, "r_forearm"),
        ("l_hip", "l_knee", 0.07, "l_thigh"),
    ]
    rot = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    return capsules_from_skeleton(pts, segs, [((0, -0.01, 1.68), rot, (0.1, 0.08, 0.115), 3)])


def test_determinism_given_seed():
    cam = seq_camera()
    np.testing.assert_array_equal(make_background(W, H, 5), make_background(W, H, 5))
    assert np.any(make_background(W, H, 5) != make_background(W, H, 6))
    assert default_materials(4) == default_materials(4)
    mats = default_materials(4)
    bg = make_background(W, H, 5)
    r1 = render_frame(person(), cam, bg, mats, np.random.default_rng(11))
    r2 = render_frame(person(), cam, bg, mats, np.random.default_rng(11))
    r3 = render_frame(person(), cam, bg, mats, np.random.default_rng(12))
    np.testing.assert_array_equal(r1.image, r2.image)
    np.testing.assert_array_equal(r1.labels, r2.labels)
    np.testing.assert_array_equal(r1.depth, r2.depth)
    assert np.any(r1.image != r3.image)
    np.testing.assert_array_equal(r1.labels, r3.labels)


# ----------------------------------------------------------------------------- (6) intersections


def brute_first_hit(o, d, inside, tmax=4.0, n=40001):
    """First t on a fine grid where ``inside(points (n, 3))`` holds, and the grid step."""
    ts = np.linspace(0.0, tmax, n)
    hit = inside(o + ts[:, None] * d)
    return (ts[np.argmax(hit)] if hit.any() else np.inf), ts[1] - ts[0]


def seg_dist(p, a, b):
    ba = b - a
    h = np.clip(((p - a) @ ba) / max(ba @ ba, 1e-300), 0.0, 1.0)
    return np.linalg.norm(p - a - h[:, None] * ba, axis=-1)


def test_ray_capsule_against_brute_force():
    rng = np.random.default_rng(0)
    checked = hits = 0
    for i in range(150):
        a = rng.uniform(-0.3, 0.3, 3)
        b = a if i % 10 == 0 else a + rng.uniform(-0.6, 0.6, 3)  # some spheres (a == b)
        r = rng.uniform(0.05, 0.25)
        o = rng.normal(size=3)
        o = 1.5 * o / np.linalg.norm(o)
        target = (a + b) / 2 + rng.uniform(-0.4, 0.4, 3)
        if i % 15 == 1:  # rays parallel to the axis
            o = a - 1.2 * (b - a) / np.linalg.norm(b - a) + 0.5 * r * rng.normal(size=3)
            target = o + (b - a)
        d = (target - o) * rng.uniform(0.5, 2.0)  # not unit length
        tb, step = brute_first_hit(o, d, lambda p, a=a, b=b, r=r: seg_dist(p, a, b) <= r)
        ts = np.linspace(0.0, 4.0, 40001)
        margin = abs(seg_dist(o + ts[:, None] * d, a, b).min() - r)
        if margin < 2e-3 * np.linalg.norm(d):  # grazing ray: the grid cannot decide
            continue
        t = float(ray_capsule_intersect(o, d, a, b, np.asarray(r)))
        checked += 1
        hits += np.isfinite(tb)
        assert np.isfinite(t) == np.isfinite(tb), i
        if np.isfinite(tb):
            assert abs(t - tb) <= step, i
            assert seg_dist((o + t * d)[None], a, b)[0] == pytest.approx(r, abs=1e-9)
    assert checked > 100 and 30 < hits < checked - 20


def test_ray_ellipsoid_against_brute_force():
    rng = np.random.default_rng(1)
    checked = hits = 0
    for i in range(100):
        c = rng.uniform(-0.2, 0.2, 3)
        Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        ax = rng.uniform(0.05, 0.3, 3)
        o = rng.normal(size=3)
        o = 1.5 * o / np.linalg.norm(o)
        d = c + rng.uniform(-0.35, 0.35, 3) - o

        def inside(p, c=c, Q=Q, ax=ax):
            return np.sum(((p - c) @ Q / ax) ** 2, -1) <= 1

        tb, step = brute_first_hit(o, d, inside)
        ts = np.linspace(0.0, 4.0, 40001)
        g = np.sqrt(np.sum(((o + ts[:, None] * d - c) @ Q / ax) ** 2, -1))
        if abs(g.min() - 1) < 1e-2:  # grazing ray
            continue
        t = float(ray_ellipsoid_intersect(o, d, c, Q, ax))
        checked += 1
        hits += np.isfinite(tb)
        assert np.isfinite(t) == np.isfinite(tb), i
        if np.isfinite(tb):
            assert abs(t - tb) <= step, i
    assert checked > 60 and 15 < hits < checked - 10


def test_culling_matches_full_grid_brute_force():
    """Screen-space bounds lose nothing: labels equal an all-pixels x all-primitives argmin,
    including a capsule that reaches behind the camera."""
    cam = seq_camera()
    body0 = person()
    # add a capsule passing the camera plane (the camera is at y = -3)
    body = Body3D(
        np.concatenate([body0.cap_a, [[0.5, -4.0, 1.0]]]),
        np.concatenate([body0.cap_b, [[0.5, -1.0, 1.3]]]),
        np.concatenate([body0.cap_radius, [0.1]]),
        np.concatenate([body0.cap_part, [20]]),
        None,
        body0.ell_center,
        body0.ell_rotation,
        body0.ell_axes,
        body0.ell_part,
    )
    _, labels, depth = render_layers(
        body, cam, flat_bg(), default_materials(0) | {20: Material((9, 9, 9))}
    )
    Kc, R, t, _ = cam_np(cam)
    pix = all_pixels()
    dirs = np.concatenate([pix, np.ones((len(pix), 1))], 1) @ np.linalg.inv(Kc).T @ R
    o = -R.T @ t
    ts = [
        ray_capsule_intersect(o, dirs, a, b, r)
        for a, b, r in zip(body.cap_a, body.cap_b, body.cap_radius)
    ]
    ts += [
        ray_ellipsoid_intersect(o, dirs, c, q, ax)
        for c, q, ax in zip(body.ell_center, body.ell_rotation, body.ell_axes)
    ]
    ts = np.stack(ts)  # world direction has camera z = 1, so t is the z-depth
    parts = np.concatenate([body.cap_part, body.ell_part])
    ref = np.where(np.isfinite(ts.min(0)), parts[ts.argmin(0)], -1).reshape(H, W)
    assert np.count_nonzero(ref == 20) > 100 and np.count_nonzero(ref == 3) > 100
    np.testing.assert_array_equal(labels, ref)
    np.testing.assert_allclose(depth, ts.min(0).reshape(H, W), rtol=1e-9)


# ----------------------------------------------------------------------------- (7) shading


def test_lambertian_brightest_pixel_faces_light():
    cam = eye_camera()
    c, r = np.array([0.1, -0.05, 2.0]), 0.3
    light = np.array([-0.5, -0.4, -0.75])  # towards the light; camera looks along +z
    L = light / np.linalg.norm(light)
    img, labels, depth = render_layers(sphere(c, r), cam, flat_bg(0), GREY, light_dir=light)
    v, u = np.nonzero(labels == 0)
    p = depth[v, u][:, None] * np.stack([(u - 160) / F, (v - 120) / F, np.ones_like(u)], -1)
    n = (p - c) / r
    k = np.argmax(img[v, u, 0])
    assert n[k] @ L >= (n @ L).max() - 1e-3
    # ... and it is where the point c + r L projects.
    x = c + r * L
    np.testing.assert_allclose([u[k], v[k]], (K @ x / x[2])[:2], atol=1.5)
    # Lambert's law itself on every pixel: 128 * (0.35 + 0.65 max(0, n.L)).
    np.testing.assert_allclose(img[v, u, 0], 128 * (0.35 + 0.65 * np.maximum(n @ L, 0)), atol=1e-6)


# ----------------------------------------------------------------------------- texture, blur


def test_stripes_follow_axial_coordinate():
    cam = eye_camera()
    a, b, r, scale = np.array([0.0, -0.3, 2.0]), np.array([0.0, 0.35, 2.0]), 0.1, 0.05
    mats = {0: Material((0, 0, 255), "stripes", (255, 0, 0), scale)}
    img, labels, depth = render_layers(Body3D(a[None], b[None], [r], [0]), cam, flat_bg(), mats)
    v = np.nonzero(labels[:, 160] == 0)[0]
    p = depth[v, 160][:, None] * np.stack([0 * v, (v - 120) / F, np.ones_like(v)], -1)
    s = (p - a) @ (b - a) / np.linalg.norm(b - a)
    f = (s / scale) % 1
    keep = (f > 0.05) & (f < 0.95)  # away from stripe edges
    red = img[v, 160, 0] > img[v, 160, 2]
    assert keep.sum() > 100
    np.testing.assert_array_equal(red[keep], (np.floor(s / scale) % 2 == 1)[keep])


def rot(axis, angle):
    return cv2.Rodrigues(np.asarray(axis, float) / np.linalg.norm(axis) * angle)[0]


@pytest.mark.parametrize("pattern", ["checker", "dots", "stripes"])
def test_texture_moves_with_body(pattern):
    """Moving body, light and camera together by one rigid motion leaves the image unchanged."""
    mats = {
        0: Material((30, 60, 200), pattern, (220, 200, 20), 0.04),
        3: Material((200, 150, 120), pattern, (40, 20, 10), 0.03),
    }
    a, b = np.array([[-0.2, 0.1, 2.1]]), np.array([[0.25, -0.1, 1.9]])
    ref = np.array([[0.0, 0.0, 1.0]])
    erot = rot([1, 2, 3], 0.7)
    body = Body3D(a, b, [0.12], [0], ref, [[0.1, 0.25, 1.8]], erot[None], [[0.1, 0.07, 0.12]], [3])
    light = np.array([0.2, -0.5, -0.8])
    img0, lab0, dep0 = render_layers(body, eye_camera(), flat_bg(), mats, light_dir=light)

    Q, s = rot([0.3, -1.0, 0.4], 1.1), np.array([0.5, -2.0, 0.7])  # world motion X -> Q X + s
    moved = Body3D(
        a @ Q.T + s,
        b @ Q.T + s,
        [0.12],
        [0],
        ref @ Q.T,
        [[0.1, 0.25, 1.8]] @ Q.T + s,
        (Q @ erot)[None],
        [[0.1, 0.07, 0.12]],
        [3],
    )
    cam = Camera.from_arrays(K, Q.T, -Q.T @ s, None, (W, H), dtype=torch.float64)  # follows
    img1, lab1, dep1 = render_layers(moved, cam, flat_bg(), mats, light_dir=Q @ light)
    assert np.count_nonzero(lab0 == 0) > 1000 and np.count_nonzero(lab0 == 3) > 500
    same = lab0 == lab1
    assert same.mean() > 0.9995
    np.testing.assert_allclose(dep1[same & (lab0 >= 0)], dep0[same & (lab0 >= 0)], rtol=1e-9)
    assert np.mean(np.abs(img1 - img0)[same] > 1e-6) < 1e-3  # pattern edges may flip

    # Turning the reference vector about the axis turns phi-dependent patterns only.
    axis = (b - a)[0] / np.linalg.norm(b - a)
    spun = Body3D(
        a,
        b,
        [0.12],
        [0],
        (rot(axis, 0.6) @ ref[0])[None],
        body.ell_center,
        body.ell_rotation,
        body.ell_axes,
        body.ell_part,
    )
    img2, _, _ = render_layers(spun, eye_camera(), flat_bg(), mats, light_dir=light)
    changed = np.abs(img2 - img0).max(-1)[lab0 == 0] > 1
    assert (changed.mean() > 0.05) == (pattern != "stripes")


def test_motion_blur_is_mean_of_subframes():
    cam = seq_camera()
    bg = make_background(W, H, 0)
    mats = default_materials(0)
    subs = []
    for k in range(3):
        sh = np.array([0.03 * k, 0.0, 0.0])
        base = person()
        subs.append(
            Body3D(
                base.cap_a + sh,
                base.cap_b + sh,
                base.cap_radius,
                base.cap_part,
                base.cap_ref,
                base.ell_center + sh,
                base.ell_rotation,
                base.ell_axes,
                base.ell_part,
            )
        )
    layers = [render_layers(x, cam, bg, mats) for x in subs]
    res = render_frame(subs, cam, bg, mats, None, noise_sigma=0.0)
    expect = np.clip(np.rint(np.mean([x[0] for x in layers], axis=0)), 0, 255)
    np.testing.assert_array_equal(res.image, expect)
    np.testing.assert_array_equal(res.labels, layers[1][1])
    np.testing.assert_array_equal(res.depth, layers[1][2])


# ----------------------------------------------------------------------------- API


def test_capsules_from_skeleton_and_default_refs():
    body = person()
    assert body.cap_a.shape == (7, 3) and body.ell_center.shape == (1, 3)
    assert body.cap_part[0] == PART_IDS["torso"] and body.ell_part[0] == 3
    np.testing.assert_allclose(body.cap_a[2], [0.18, 0, 1.42])
    ax = body.cap_b - body.cap_a
    np.testing.assert_allclose(np.linalg.norm(body.cap_ref, axis=-1), 1.0)
    np.testing.assert_allclose(np.sum(ax * body.cap_ref, -1), 0.0, atol=1e-12)
    tb = Body3D(
        torch.tensor(body.cap_a, requires_grad=True),
        torch.tensor(body.cap_b),
        torch.tensor(body.cap_radius),
        torch.tensor(body.cap_part),
    )
    np.testing.assert_array_equal(tb.cap_a, body.cap_a)
    assert tb.cap_part.dtype == np.int64
    pts = {"x": (0, 0, 0), "y": (1, 0, 0)}
    b2 = capsules_from_skeleton(pts, [("x", "y", 0.1, 4, (0, 0, 1)), ("x", "y", 0.1, 5)])
    np.testing.assert_allclose(b2.cap_ref[0], [0, 0, 1])
    assert abs(b2.cap_ref[1] @ [1, 0, 0]) < 1e-12  # axis along the hint: fallback used
    with pytest.raises(KeyError, match="nope"):
        capsules_from_skeleton(pts, [("x", "nope", 0.1, 4)])
    with pytest.raises(KeyError, match="unknown part"):
        capsules_from_skeleton(pts, [("x", "y", 0.1, "tail")])


def test_input_errors():
    with pytest.raises(ValueError, match=r"cap_b: expected shape \(2, 3\)"):
        Body3D(np.zeros((2, 3)), np.zeros((3, 3)), [0.1, 0.1], [0, 0])
    with pytest.raises(ValueError, match="positive"):
        Body3D(np.zeros((1, 3)), np.ones((1, 3)), [0.0], [0])
    with pytest.raises(ValueError, match="orthonormal"):
        Body3D(
            np.zeros((0, 3)),
            np.zeros((0, 3)),
            [],
            [],
            None,
            [[0, 0, 2]],
            [2 * np.eye(3)],
            [[1, 1, 1]],
            [0],
        )
    with pytest.raises(ValueError, match="pattern"):
        Material((1, 2, 3), "plaid")
    body = sphere((0, 0, 2), 0.1, part=9)
    with pytest.raises(KeyError, match=r"\[9\]"):
        render_layers(body, eye_camera(), flat_bg(), GREY)
    with pytest.raises(ValueError, match=r"background: expected shape \(240, 320, 3\)"):
        render_layers(sphere((0, 0, 2), 0.1), eye_camera(), np.zeros((10, 10, 3)), GREY)
    with pytest.raises(ValueError, match="rng"):
        render_frame(sphere((0, 0, 2), 0.1), eye_camera(), flat_bg(), GREY, None, 2.0)


def test_empty_body_renders_background():
    empty = Body3D(np.zeros((0, 3)), np.zeros((0, 3)), [], np.zeros(0, int))
    bg = make_background(W, H, 2)
    res = render_frame(empty, seq_camera(), bg, GREY, None, noise_sigma=0.0)
    np.testing.assert_array_equal(res.image, bg)
    assert np.all(res.labels == -1) and np.all(np.isinf(res.depth))
