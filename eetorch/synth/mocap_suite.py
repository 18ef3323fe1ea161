"""The motion-capture benchmark: real CMU motion on a figure built from the mocap skeleton.

:func:`write_mocap_suite` renders a development set (to tune on) and a test set (never
tuned to), split by clip so that no motion appears in both, into ``OUT/dev/<name>/`` and
``OUT/test/<name>/`` (sequence directories of the shared format), with ``OUT/suite.json``
listing every sequence, its split and its variant.

Every sequence is one :class:`MocapVariant`: a window of a clip chosen from its most
active part (:func:`active_window`), played at natural speed or slowed down (0.5x), on the
spot (horizontal pelvis translation removed) or moving about as captured, on a body shape
of its own (:func:`~eetorch.synth.mocap_figure.random_shape`), seen by a camera at a
given height and azimuth from the subject's mean facing, in a room with its own clothing,
lighting, clutter, sensor noise, JPEG compression, motion blur, with or without a
background plate, and possibly a second person or moving clutter behind the subject.

Ground truth (``joints3d.npz``) is the mocap skeleton's standard joints
(:data:`eetorch.data.bvh.STANDARD_MAPPINGS` on the proportion-scaled skeleton), and
``initial_pose`` is its frame 0. ``mocap.npz`` holds all BVH joint positions.

Everything is deterministic from the suite seed and the sequence names.

Variant tags (``suite.json`` ``tag``): ``slow_on_spot``, ``natural_on_spot``, ``moving``.
"""

from __future__ import annotations

import itertools
import json
import logging
import time
import zlib
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import cv2
import numpy as np

from eetorch.data.bvh import BVH, parse_bvh
from eetorch.data.joint_mapping import JointMapping
from eetorch.data.sequence import STANDARD_JOINTS, write_sequence
from eetorch.synth.figure import FigureSequence
from eetorch.synth.mocap_figure import (
    MocapClip,
    build_mocap_figure,
    merge_figures,
    mocap_clip,
    random_shape,
)
from eetorch.synth.scene import Material, make_background, wardrobe
from eetorch.synth.suite import _camera, frame_camera, turned_facing

log = logging.getLogger(__name__)

GENERATOR_VERSION = "synth-mocap-1"
"""Version of the mocap sequence generator."""

TAGS: tuple[str, ...] = ("slow_on_spot", "natural_on_spot", "moving")
"""Variant tags: playback speed and whether the subject moves about."""

SECOND_PERSON_PART_OFFSET = 100
"""Part ids of a second person are those of :data:`~eetorch.synth.scene.PART_IDS` plus this."""

CLUTTER_PART = 200
"""Part id of the moving clutter (``200 + k`` for object ``k``)."""


PROPS: dict[str, str] = {
    "cmu_14_27": "stool",
    "cmu_14_31": "stool",
    "cmu_14_32": "stool",
    "cmu_14_21": "steps",
}
"""Clips whose subject needs furniture: a stool to sit on (with foot rests where the feet
are lifted) or steps to climb. Where and how high is found from the motion itself."""

PROP_PART = 300
"""Part id of props (``300``: wood, ``301``: metal)."""


@dataclass(frozen=True)
class MocapVariant:
    """One sequence of the mocap suite.

    Attributes:
        name: sequence name (unique within its split).
        split: ``"dev"`` or ``"test"``.
        clip: BVH file stem, e.g. ``"cmu_13_26"``.
        tag: one of :data:`TAGS`.
        seconds: length of the rendered sequence, seconds (window ``seconds * speed``).
        start: window start in the clip, seconds (``None``: :func:`active_window`).
        size: ``(W, H)``.
        azimuth: camera azimuth from the subject's mean facing, degrees.
        camera_height: metres above the floor.
        camera_distance: metres in front of the subject's nearest pelvis position.
        plate: write ``background.png``.
        clutter: ``"none"``, ``"person"`` (a second person, another clip of the same split,
            further back) or ``"moving"`` (objects moving behind the subject).
        second_clip: the second person's clip (for ``clutter="person"``).
        clothing: :data:`~eetorch.synth.scene.CLOTHING`.
        background_clutter: extra static objects in the room.
        light: ``(azimuth deg, elevation deg, strength)`` of the light; strength scales
            the person's shading and the room.
        noise_sigma: sensor noise, grey levels.
        jpeg_quality: encode/decode every frame as JPEG at this quality (``None``: off).
        motion_blur: average sub-frames over half a frame interval (natural speed only).
        seed: the variant's own seed (shape, clothing, room, noise).
    """

    name: str
    split: str
    clip: str
    tag: str
    seconds: float = 5.0
    start: float | None = None
    size: tuple[int, int] = (320, 240)
    azimuth: float = 0.0
    camera_height: float = 1.3
    camera_distance: float = 3.2
    plate: bool = True
    clutter: str = "none"
    second_clip: str | None = None
    clothing: str = "striped"
    background_clutter: int = 0
    light: tuple[float, float, float] = (30.0, 50.0, 1.0)
    noise_sigma: float = 2.0
    jpeg_quality: int | None = None
    motion_blur: bool = False
    seed: int = 0
    extra: dict = field(default_factory=dict)

    @property
    def speed(self) -> float:
        return 0.5 if self.tag == "slow_on_spot" else 1.0

    @property
    def on_spot(self) -> bool:
        return self.tag != "moving"


# ----------------------------------------------------------------------------- windows


def active_window(
    bvh: BVH,
    duration: float,
    on_spot: bool,
    fps: float = 10.0,
    max_extent: float = 1.8,
    lead_in: float = 0.5,
    mapping: JointMapping | None = None,
) -> float:
    """Start (seconds) of the ``duration``-second window with the most motion.

    Among windows whose pelvis path fits in a ``max_extent``-metre square (horizontally;
    the camera frames the whole path, so a longer one shrinks the subject), or the one with
    the smallest path when none does.

    Motion is the mean speed of head, elbows and wrists relative to the pelvis, plus half
    the pelvis's own horizontal speed (minus half of it when ``on_spot``: exercises in
    place are preferred), on the clip sampled at ``fps``.

    Args:
        bvh: the clip.
        duration: window length, source seconds (clipped to the clip's length).
        on_spot: ignore the translation of the pelvis.
        fps: sampling rate of the search.
        lead_in: windows start at least this many seconds into the clip: the first frame of
            some clips is not continuous with the next (cmu_14_04, cmu_14_31: the joints jump
            0.5 m between frames 0 and 1), and that jump would count as the most motion.
        mapping: the skeleton's joint mapping (:func:`~eetorch.synth.mocap_figure.mocap_clip`).
    """
    total = (bvh.num_frames - 1) / bvh.fps
    if duration >= total - lead_in:
        return min(lead_in, max(0.0, total - duration))
    c = mocap_clip(bvh, 0.0, total, fps=fps, floor=False, mapping=mapping)
    S = c.standard
    idx = [STANDARD_JOINTS.index(n) for n in ("head", "l_wrist", "r_wrist", "l_elbow", "r_elbow")]
    rel = S[:, idx] - S[:, :1]
    v = np.linalg.norm(np.diff(rel, axis=0), axis=-1).mean(1)
    walk = np.linalg.norm(np.diff(S[:, 0, :2], axis=0), axis=-1)
    v = v + (-0.5 if on_spot else 0.5) * walk  # on the spot: prefer motion in place
    n = min(max(1, int(round(duration * fps))), v.shape[0])
    csum = np.concatenate([[0.0], np.cumsum(v)])
    score = csum[n:] - csum[:-n]
    p = S[:, 0, :2]
    extent = np.array([np.ptp(p[i : i + n + 1], axis=0).max() for i in range(score.shape[0])])
    early = np.arange(score.shape[0]) < lead_in * fps
    ok = (extent <= max_extent) & ~early
    if not ok.any():
        ok = (extent <= extent[~early].min() + 1e-9) & ~early
    return float(np.argmax(np.where(ok, score, -np.inf)) / fps)


# ----------------------------------------------------------------------------- plan


def _sub_seed(seed: int, name: str) -> int:
    return int(np.random.SeedSequence([int(seed), zlib.crc32(name.encode())]).generate_state(1)[0])


# (clip, tag, overrides). The appearance not given here is drawn from the variant's seed.
_PLAN: dict[str, list[tuple[str, str, dict]]] = {
    "dev": [
        ("cmu_13_26", "natural_on_spot", {"motion_blur": True}),
        ("cmu_13_26", "slow_on_spot", {"size": (640, 480), "azimuth": -15.0}),
        ("cmu_14_04", "natural_on_spot", {"clothing": "low_contrast", "azimuth": 35.0}),
        ("cmu_14_12", "natural_on_spot", {"plate": False, "jpeg_quality": 70}),
        ("cmu_14_12", "slow_on_spot", {"azimuth": 55.0, "camera_height": 1.9}),
        ("cmu_88_10", "natural_on_spot", {"clutter": "person", "second_clip": "cmu_14_04"}),
        ("cmu_88_10", "slow_on_spot", {"clutter": "moving", "background_clutter": 8}),
        ("cmu_14_27", "natural_on_spot", {"clothing": "plain", "camera_height": 0.9}),
        ("cmu_131_01", "moving", {"azimuth": -45.0}),
        ("cmu_14_27", "moving", {"size": (640, 480), "jpeg_quality": 80}),
        ("cmu_88_10", "moving", {"plate": False, "background_clutter": 6}),
        ("cmu_131_01", "natural_on_spot", {"motion_blur": True, "azimuth": 20.0}),
    ],
    "test": [
        ("cmu_14_07", "natural_on_spot", {"motion_blur": True}),
        ("cmu_14_07", "slow_on_spot", {"size": (640, 480), "azimuth": 30.0}),
        ("cmu_88_11", "natural_on_spot", {"clothing": "low_contrast", "azimuth": -40.0}),
        ("cmu_88_11", "slow_on_spot", {"plate": False, "jpeg_quality": 65}),
        ("cmu_14_31", "natural_on_spot", {"clutter": "person", "second_clip": "cmu_88_11"}),
        ("cmu_14_32", "slow_on_spot", {"azimuth": -58.0, "camera_height": 1.95}),
        ("cmu_01_01", "natural_on_spot", {"clutter": "moving", "background_clutter": 8}),
        ("cmu_131_03", "moving", {"clothing": "plain", "camera_height": 0.85}),
        ("cmu_131_02", "moving", {"azimuth": 50.0, "motion_blur": True}),
        ("cmu_14_21", "moving", {"size": (640, 480), "jpeg_quality": 75}),
        ("cmu_01_01", "moving", {"plate": False, "background_clutter": 5}),
        ("cmu_14_32", "moving", {"clutter": "person", "second_clip": "cmu_14_07"}),
        ("cmu_88_11", "moving", {"azimuth": 15.0}),
    ],
}


DEV_CLIPS: tuple[str, ...] = tuple(sorted({r[0] for r in _PLAN["dev"]}))
"""Clips of the development set (the subject's and any second person's)."""

TEST_CLIPS: tuple[str, ...] = tuple(sorted({r[0] for r in _PLAN["test"]}))
"""Clips of the test set (never tuned to)."""


def suite_plan(seed: int = 0) -> list[MocapVariant]:
    """The variants of the suite: :data:`_PLAN`, the rest of the appearance drawn per variant.

    Drawn (where the plan does not fix it): camera azimuth (``+-30`` degrees), height
    (0.8-2.0 m), distance (2.8-3.8 m), clothing, light direction and strength, background
    clutter (0-4 objects), sensor noise (1-4 grey levels), JPEG compression (half of the
    sequences, quality 60-85), sequence length (4-6 s; slowed sequences 5-6 s).
    """
    out = []
    for split, rows in _PLAN.items():
        seen: dict[str, int] = {}
        for clip, tag, over in rows:
            base = f"{clip}_{tag}"
            k = seen.get(base, 0)
            seen[base] = k + 1
            name = base if k == 0 else f"{base}_{k + 1}"
            sd = _sub_seed(seed, f"{split}/{name}")
            rng = np.random.default_rng(sd)
            draw = {
                "azimuth": float(rng.uniform(-30.0, 30.0)),
                "camera_height": float(rng.uniform(0.8, 2.0)),
                "camera_distance": float(rng.uniform(2.8, 3.8)),
                "clothing": ("striped", "plain", "striped", "plain", "low_contrast")[
                    rng.integers(5)
                ],
                "light": (
                    float(rng.uniform(-70, 70)),
                    float(rng.uniform(20, 70)),
                    float(rng.uniform(0.75, 1.15)),
                ),
                "background_clutter": int(rng.integers(0, 5)),
                "noise_sigma": float(rng.uniform(1.0, 4.0)),
                "jpeg_quality": int(rng.integers(60, 86)) if rng.uniform() < 0.5 else None,
                "seconds": float(
                    rng.uniform(5.0, 6.0) if tag == "slow_on_spot" else rng.uniform(4.0, 6.0)
                ),
            }
            draw.update(over)
            other = draw.get("second_clip")
            if other is not None and other not in {r[0] for r in rows}:
                raise ValueError(f"{split}/{name}: second person {other} is not a {split} clip")
            if other in PROPS:  # furniture is only built for the subject
                raise ValueError(f"{split}/{name}: second person {other} needs a {PROPS[other]}")
            out.append(MocapVariant(name=name, split=split, clip=clip, tag=tag, seed=sd, **draw))
    return out


# ----------------------------------------------------------------------------- rendering


def _transform(clip: MocapClip, yaw: float, offset: np.ndarray) -> MocapClip:
    """The clip rotated by ``yaw`` (radians) about ``z`` through its first pelvis, then moved."""
    c, s = np.cos(yaw), np.sin(yaw)
    Rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    p0 = clip.standard[0, 0] * np.array([1.0, 1.0, 0.0])
    X = (clip.positions - p0) @ Rz.T + p0 + offset
    St = (clip.standard - p0) @ Rz.T + p0 + offset
    return replace(clip, positions=X, rotations=Rz @ clip.rotations, standard=St)


def _moving_clutter(
    T: int, fps: float, rng: np.random.Generator, centre, right, back, reach: float
):
    """Objects moving behind the subject (at most ``reach`` metres back along ``back``): a
    rolling ball, a swinging lamp and a bobbing balloon, as a :class:`FigureSequence` with
    part ids ``CLUTTER_PART + k``."""
    t = np.arange(T) / fps
    right, back = np.asarray(right, float), np.asarray(back, float)
    base = np.asarray(centre, float) * np.array([1.0, 1.0, 0.0])
    caps_a, caps_b, radii = [], [], []
    # ball rolling across the floor, 1.5-2.5 m behind the subject
    span = rng.uniform(1.2, 2.0)
    ph = rng.uniform(0, 2 * np.pi)
    x = span * np.sin(2 * np.pi * t / rng.uniform(3.0, 5.0) + ph)
    r = rng.uniform(0.1, 0.16)
    p = base + back * min(rng.uniform(1.5, 2.5), reach) + x[:, None] * right + np.array([0, 0, r])
    caps_a.append(p)
    caps_b.append(p)
    radii.append(r)
    # lamp swinging on a cord from the ceiling
    pivot = (
        base
        + back * min(rng.uniform(1.0, 2.0), reach)
        + right * rng.uniform(-1.2, 1.2)
        + np.array([0, 0, 2.6])
    )
    ang = 0.5 * np.sin(2 * np.pi * t / rng.uniform(1.5, 2.5))
    bob = pivot + 0.9 * (
        np.sin(ang)[:, None] * right - np.cos(ang)[:, None] * np.array([0, 0, 1.0])
    )
    caps_a.append(np.broadcast_to(pivot, (T, 3)))
    caps_b.append(bob)
    radii.append(0.015)
    caps_a.append(bob)
    caps_b.append(bob - np.array([0, 0, 0.12]))
    radii.append(0.09)
    # a balloon drifting up and down
    q = base + back * min(rng.uniform(0.8, 1.6), reach) + right * rng.uniform(-1.5, 1.5)
    z = 1.2 + 0.35 * np.sin(2 * np.pi * t / rng.uniform(2.0, 4.0) + ph)
    bal = q + z[:, None] * np.array([0, 0, 1.0])
    caps_a.append(bal)
    caps_b.append(bal + np.array([0, 0, 0.05]))
    radii.append(0.13)
    n = len(caps_a)
    a = np.stack([np.broadcast_to(v, (T, 3)) for v in caps_a], 1)
    b = np.stack([np.broadcast_to(v, (T, 3)) for v in caps_b], 1)
    return FigureSequence(
        cap_a=a,
        cap_b=b,
        cap_radius=np.array(radii),
        cap_part=CLUTTER_PART + np.array([0, 1, 2, 3], dtype=np.int64),
        cap_ref=np.broadcast_to(np.array([1.0, 0.0, 0.0]), (T, n, 3)).copy(),
        cap_names=("ball", "cord", "lamp", "balloon"),
        ell_center=np.zeros((T, 0, 3)),
        ell_rotation=np.zeros((T, 0, 3, 3)),
        ell_axes=np.zeros((0, 3)),
        ell_part=np.zeros((0,), dtype=np.int64),
        ell_names=(),
    )


def _contacts(full: MocapClip, fps: float) -> list[tuple[float, np.ndarray]]:
    """Stationary feet above the floor: ``[(sole height, ankle xy)]`` over the frames."""
    from eetorch.synth.mocap_figure import _soles

    soles = _soles(full.positions, full.rotations, full.joints, full.shape)
    out = []
    for k, side in enumerate(("l", "r")):
        ank = full.joint("ankle", side)[0]
        speed = np.linalg.norm(np.gradient(ank, axis=0), axis=-1) * fps
        z = soles[:, 2 * k : 2 * k + 2].min(1)
        for i in np.flatnonzero((speed < 0.15) & (z > 0.08)):
            out.append((float(z[i]), ank[i, :2].copy()))
    return out


def _levels(contacts, gap: float = 0.06, min_count: int = 3) -> list[tuple[float, np.ndarray]]:
    """Cluster contact heights: ``[(median height, median xy)]`` from low to high."""
    if not contacts:
        return []
    order = sorted(contacts, key=lambda c: c[0])
    groups, cur = [], [order[0]]
    for c in order[1:]:
        if c[0] - cur[-1][0] > gap:
            groups.append(cur)
            cur = []
        cur.append(c)
    groups.append(cur)
    return [
        (float(np.median([c[0] for c in g])), np.median([c[1] for c in g], axis=0))
        for g in groups
        if len(g) >= min_count
    ]


def _facing_frames(clip: MocapClip) -> np.ndarray:
    lh, rh = clip.joint("hip", "l")[0], clip.joint("hip", "r")[0]
    f = np.cross(lh - rh, np.array([0.0, 0.0, 1.0]))
    f[:, 2] = 0.0
    return f / np.maximum(np.linalg.norm(f, axis=-1, keepdims=True), 1e-12)


def prop_primitives(
    bvh: BVH, shape, kind: str, fps: float = 10.0, mapping: JointMapping | None = None
) -> list[tuple]:
    """Static furniture for a clip in the coordinates of :func:`mocap_clip` (floor at 0,
    not on the spot): ``[(a (3,), b (3,), radius, part)]`` capsules and
    ``[(centre, rotation, semi_axes, part)]`` ellipsoids as ``("cap" | "ell", ...)`` tuples.

    ``"stool"``: a round seat under the sitting pelvis (its top at the underside of the
    thighs), four legs and a foot-rest ring at every height where the feet rest lifted;
    ``"steps"``: a stair of stacked logs, one column per height the feet stand on.
    ``mapping``: the skeleton's joint mapping (:func:`~eetorch.synth.mocap_figure.mocap_clip`).
    """
    total = (bvh.num_frames - 1) / bvh.fps
    full = mocap_clip(bvh, 0.0, total, fps=fps, shape=shape, mapping=mapping)
    out: list[tuple] = []
    wood, metal = PROP_PART, PROP_PART + 1
    up = np.array([0.0, 0.0, 1.0])
    if kind == "stool":
        pel = full.standard[:, 0]
        stand = float(np.percentile(pel[:, 2], 90))
        speed = np.linalg.norm(np.gradient(pel[:, :2], axis=0), axis=-1) * fps
        sit = (pel[:, 2] < stand - 0.1) & (speed < 0.1)
        if sit.sum() < 5:
            return out
        f = _facing_frames(full)[sit].mean(0)
        f /= max(np.linalg.norm(f), 1e-9)
        centre = np.median(pel[sit], axis=0)
        centre[:2] -= 0.06 * f[:2]
        top = float(np.median(pel[sit, 2]) - shape.thigh_radius * shape.girth + 0.01)
        rad = 0.17
        out.append(("ell", np.array([centre[0], centre[1], top - 0.025]), np.eye(3),
                    np.array([rad, rad, 0.025]), wood))  # fmt: skip
        legs = []
        for k in range(4):
            a = np.pi / 4 + k * np.pi / 2
            d = np.array([np.cos(a), np.sin(a), 0.0])
            foot = centre * [1, 1, 0] + (rad + 0.03) * d + 0.02 * up
            head = centre * [1, 1, 0] + 0.75 * rad * d + (top - 0.05) * up
            legs.append((foot, head))
            out.append(("cap", foot, head, 0.02, metal))
        for z, _ in _levels([c for c in _contacts(full, fps)]):
            if z > top - 0.1:
                continue
            w = (z - 0.02) / max(top - 0.07, 1e-3)
            ring = [fo + w * (he - fo) - 0.015 * up for fo, he in legs]
            for k in range(4):
                out.append(("cap", ring[k], ring[(k + 1) % 4], 0.015, metal))
    elif kind == "steps":
        levels = _levels(_contacts(full, fps))
        if not levels:
            return out
        xy = np.array([lv[1] for lv in levels])
        d = xy[-1] - xy[0] if len(levels) > 1 else _facing_frames(full).mean(0)[:2]
        d = d / max(np.linalg.norm(d), 1e-9)
        lat = np.array([-d[1], d[0], 0.0])
        for z, c in levels:
            n = max(1, int(round(z / 0.2)))
            r = z / (2 * n)
            for i in range(n):
                mid = np.array([c[0], c[1], (2 * i + 1) * r])
                out.append(("cap", mid - 0.45 * lat, mid + 0.45 * lat, r, wood))
    else:
        raise ValueError(f"unknown prop kind {kind!r}")
    return out


def _prop_figure(prims: list[tuple], shift_xy: np.ndarray) -> FigureSequence:
    """Props as a :class:`FigureSequence`, moved by the clip's on-spot shift ``(T, 2)``."""
    T = shift_xy.shape[0]
    sh = np.concatenate([shift_xy, np.zeros((T, 1))], axis=1)[:, None]  # (T, 1, 3)
    caps = [p for p in prims if p[0] == "cap"]
    ells = [p for p in prims if p[0] == "ell"]
    ca = np.array([p[1] for p in caps]).reshape(-1, 3)
    cb = np.array([p[2] for p in caps]).reshape(-1, 3)
    ref = np.broadcast_to(np.array([1.0, 0.0, 0.0]), (T, len(caps), 3)).copy()
    return FigureSequence(
        cap_a=ca[None] + sh,
        cap_b=cb[None] + sh,
        cap_radius=np.array([p[3] for p in caps], dtype=np.float64),
        cap_part=np.array([p[4] for p in caps], dtype=np.int64),
        cap_ref=ref,
        cap_names=tuple(f"prop_cap{k}" for k in range(len(caps))),
        ell_center=np.array([p[1] for p in ells]).reshape(-1, 3)[None] + sh,
        ell_rotation=np.broadcast_to(
            np.array([p[2] for p in ells]).reshape(-1, 3, 3), (T, len(ells), 3, 3)
        ).copy(),
        ell_axes=np.array([p[3] for p in ells], dtype=np.float64).reshape(-1, 3),
        ell_part=np.array([p[4] for p in ells], dtype=np.int64),
        ell_names=tuple(f"prop_ell{k}" for k in range(len(ells))),
    )


def _clutter_materials(rng: np.random.Generator) -> dict[int, Material]:
    cols = [(220, 40, 40), (30, 110, 220), (240, 200, 30), (40, 170, 80), (230, 230, 225)]
    pick = rng.permutation(len(cols))
    return {
        CLUTTER_PART + 0: Material(cols[pick[0]], "stripes", cols[pick[1]], 0.08),
        CLUTTER_PART + 1: Material((40, 40, 40)),
        CLUTTER_PART + 2: Material(cols[pick[2]]),
        CLUTTER_PART + 3: Material(cols[pick[3]]),
    }


def _light(light: Sequence[float], facing: np.ndarray) -> tuple[np.ndarray, float, float]:
    """World light direction, ambient and diffuse from ``(azimuth, elevation, strength)``;
    the azimuth is measured from the subject's facing (0: light from the front)."""
    az, el, strength = (float(v) for v in light)
    base = np.arctan2(facing[1], facing[0]) + np.radians(az)
    e = np.radians(el)
    d = np.array([np.cos(e) * np.cos(base), np.cos(e) * np.sin(base), np.sin(e)])
    return d, 0.33 * strength, 0.67 * strength


def _find(bvh_dir: Path, clip: str) -> Path:
    p = bvh_dir / f"{clip}.bvh"
    if not p.is_file():
        raise FileNotFoundError(f"BVH clip {p} not found")
    return p


def plan_clip(
    v: MocapVariant, bvh: BVH, fps: float = 25.0, mapping: JointMapping | None = None
) -> tuple[float, float]:
    """``(start, duration)`` of the variant's window in source seconds (``mapping``: the
    skeleton's joint mapping, for :func:`active_window`)."""
    total = (bvh.num_frames - 1) / bvh.fps
    duration = min(v.seconds * v.speed, total)
    start = (
        v.start if v.start is not None else active_window(bvh, duration, v.on_spot, mapping=mapping)
    )
    return float(start), float(duration)


def render_mocap_sequence(
    out_dir: str | Path,
    variant: MocapVariant,
    bvh_dir: str | Path,
    *,
    fps: float = 25.0,
    max_frames: int | None = None,
    blur_samples: int = 3,
    progress: bool = False,
    overwrite: bool = False,
    mapping: JointMapping | None = None,
    first_frames: int | None = None,
) -> dict:
    """Render one variant into ``out_dir`` (a sequence directory of the shared format).

    Args:
        out_dir: the sequence directory.
        variant: what to render.
        bvh_dir: folder of the BVH clips.
        fps: frame rate of the sequence.
        max_frames: cut the sequence to this many frames (quick tests).
        blur_samples: sub-frames for motion blur.
        progress: tqdm progress bar.
        overwrite: replace an existing sequence.
        mapping: the joint mapping of the subject's skeleton
            (:func:`eetorch.data.joint_mapping.read_joint_mapping`; ``None``: its naming's
            tables), used wherever its clip is built (not for a second person's clip).
        first_frames: write only the first frames of the sequence planned whole (its camera,
            room and other people as the whole sequence's; ``max_frames`` instead plans a
            shorter one): the same frames at another ``size``, for instance.

    Returns:
        The variant's description (as written to ``synth.json``).
    """
    v = variant
    t0 = time.perf_counter()
    bvh_dir = Path(bvh_dir)
    bvh = parse_bvh(_find(bvh_dir, v.clip))
    rng = np.random.default_rng(v.seed)
    seeds = {
        k: int(x)
        for k, x in zip(("shape", "wear", "room", "noise", "other"), rng.integers(0, 2**31, 5))
    }
    shape = random_shape(np.random.default_rng(seeds["shape"]))
    start, duration = plan_clip(v, bvh, fps, mapping)
    clip = mocap_clip(
        bvh, start, duration, fps=fps, speed=v.speed, on_spot=v.on_spot, shape=shape,
        mapping=mapping,
    )  # fmt: skip
    if max_frames is not None and len(clip) > max_frames:
        clip = _cut(clip, max_frames)
    T = len(clip)
    figure = build_mocap_figure(clip)
    blur = None
    offsets = np.linspace(-0.25, 0.25, blur_samples)
    if v.motion_blur and blur_samples > 1:
        sub = mocap_clip(
            bvh, start, duration, fps=fps, speed=v.speed, on_spot=v.on_spot, shape=shape,
            subframes=offsets, mapping=mapping,
        )  # fmt: skip
        blur = build_mocap_figure(_cut(sub, T * blur_samples))

    W, H = v.size
    facing = clip.facing()
    view = turned_facing(facing, v.azimuth)  # from the subject towards the camera
    pts, radii = figure.bounding_points()
    cam = frame_camera(
        pts.reshape(-1, 3), np.tile(radii, T), view, W, H, v.camera_distance, v.camera_height,
        margin=0.06, anchor=clip.standard[:, 0],
    )  # fmt: skip
    camera = _camera(cam, W, H)

    # the room's back wall stands behind the subject's whole path; the painted floor meets
    # it where the foot of that wall projects, so that floor, subject and anything further
    # back (second person, clutter) agree
    right = np.cross(view, np.array([0.0, 0.0, 1.0]))  # camera's right, horizontal
    centre = clip.standard[:, 0].mean(0)
    behind = float(((centre - clip.standard[:, 0]) @ view).max())
    wall = behind + float(np.random.default_rng(seeds["room"]).uniform(2.4, 3.4))
    foot = centre - wall * view
    foot[2] = 0.0
    xc = np.asarray(cam["R"]) @ foot + np.asarray(cam["t"])
    floor_row = float((np.asarray(cam["K"])[1] @ xc) / xc[2]) / H

    light_dir, ambient, diffuse = _light(v.light, facing)
    strength = v.light[2]
    room = make_background(W, H, seeds["room"], clutter=v.background_clutter, floor_row=floor_row)
    room = np.clip(np.rint(room * (0.55 + 0.45 * strength)), 0, 255).astype(np.uint8)
    wall_rgb = tuple(float(c) for c in np.median(room[: H // 2].reshape(-1, 3), axis=0))
    materials = dict(wardrobe(seeds["wear"], v.clothing, reference=wall_rgb))

    scene = figure
    extra: dict = {}
    kind = PROPS.get(v.clip)
    if kind is not None:
        prims = prop_primitives(bvh, shape, kind, mapping=mapping)
        if prims:
            props = _prop_figure(prims, clip.shift[:, :2])
            scene = merge_figures(scene, props)
            if blur is not None:
                blur = merge_figures(blur, _repeat(props, blur_samples))
            materials[PROP_PART] = Material((150, 108, 70), "stripes", (128, 90, 58), 0.04)
            materials[PROP_PART + 1] = Material((70, 72, 78))
            extra["props"] = kind
    orng = np.random.default_rng(seeds["other"])
    if v.clutter == "person":
        if v.second_clip is None:
            raise ValueError(f"{v.name}: clutter='person' needs second_clip")
        b2 = parse_bvh(_find(bvh_dir, v.second_clip))
        total2 = (b2.num_frames - 1) / b2.fps
        d2 = min((T - 1) / fps, total2)
        s2 = active_window(b2, d2, True)
        c2 = mocap_clip(b2, s2, d2, fps=fps, on_spot=True, shape=random_shape(orng))
        c2 = _pad(c2, T)
        # further back, to one side, facing the camera roughly: of a few candidate places
        # the one that keeps most of the person in the picture
        K, Rc, tc = (np.asarray(cam[k], dtype=np.float64) for k in ("K", "R", "t"))
        depth = float(Rc[2] @ centre + tc[2])
        f2 = c2.facing()
        yaw = np.arctan2(view[1], view[0]) - np.arctan2(f2[1], f2[0]) + orng.uniform(-0.6, 0.6)
        p0 = c2.standard[0, 0]
        best = None
        for back in np.linspace(1.2, max(1.3, min(2.6, wall - 0.5)), 4):
            for frac in (0.25, 0.32, 0.4):
                for sg in (-1.0, 1.0):
                    side = sg * frac * W / K[0, 0] * (depth + back)
                    target = centre - back * view + side * right
                    cand = _transform(
                        c2, yaw, np.array([target[0] - p0[0], target[1] - p0[1], 0.0])
                    )
                    xc = cand.standard.reshape(-1, 3) @ Rc.T + tc
                    uv = xc @ K.T
                    uv = uv[:, :2] / uv[:, 2:3]
                    inside = (uv[:, 0] > 0) & (uv[:, 0] < W) & (uv[:, 1] > 0) & (uv[:, 1] < H)
                    score = float(inside.mean()) + 1e-3 * orng.uniform()
                    if best is None or score > best[0]:
                        best = (score, cand, float(back), float(side))
        _, c2, back, side = best
        scene = merge_figures(scene, build_mocap_figure(c2, SECOND_PERSON_PART_OFFSET))
        if blur is not None:
            blur = merge_figures(
                blur, _repeat(build_mocap_figure(c2, SECOND_PERSON_PART_OFFSET), blur_samples)
            )
        materials.update(wardrobe(seeds["other"], "striped", part_offset=SECOND_PERSON_PART_OFFSET))
        extra |= {"second_clip": v.second_clip, "second_window": [round(s2, 3), round(d2, 3)],
                 "second_back_m": round(back, 3), "second_side_m": round(side, 3)}  # fmt: skip
    elif v.clutter == "moving":
        mc = _moving_clutter(T, fps, orng, centre, right, -view, wall - 0.3)
        scene = merge_figures(scene, mc)
        if blur is not None:
            blur = merge_figures(blur, _repeat(mc, blur_samples))
        materials.update(_clutter_materials(orng))
    elif v.clutter != "none":
        raise ValueError(f"{v.name}: clutter must be none, person or moving, got {v.clutter!r}")

    from eetorch.synth.suite import render_frames

    def frames() -> Iterator[np.ndarray]:
        it = render_frames(
            scene, camera, room, materials, seed=seeds["noise"], noise_sigma=v.noise_sigma,
            illumination_drift=True, blur=blur, blur_samples=blur_samples,
            light_dir=light_dir, ambient=ambient, diffuse=diffuse,
        )  # fmt: skip
        if progress:
            from tqdm.auto import tqdm

            it = tqdm(it, total=T, desc=v.name, unit="frame", leave=False)
        for res in it:
            img = res.image
            if v.jpeg_quality is not None:
                ok, buf = cv2.imencode(".jpg", cv2.cvtColor(img, cv2.COLOR_RGB2BGR),
                                       [cv2.IMWRITE_JPEG_QUALITY, int(v.jpeg_quality)])  # fmt: skip
                if not ok:
                    raise RuntimeError("JPEG encoding failed")
                img = cv2.cvtColor(cv2.imdecode(buf, cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
            yield img

    out = Path(out_dir)
    names = np.asarray(clip.bvh.names, dtype=str)
    n = T if first_frames is None else max(1, min(T, int(first_frames)))
    write_sequence(
        out,
        name=v.name,
        fps=fps,
        camera=cam,
        frames=itertools.islice(frames(), n),
        background=room if v.plate else None,
        joints3d=clip.standard[:n],
        joint_names=STANDARD_JOINTS,
        initial_joints=clip.standard[0],
        extra_npz={"mocap.npz": {"positions": clip.positions[:n], "joint_names": names}},
        overwrite=overwrite,
    )
    if not v.plate and (out / "background.png").exists():  # an earlier render's plate
        (out / "background.png").unlink()
    info = {
        "generator": GENERATOR_VERSION,
        "name": v.name,
        "split": v.split,
        "tag": v.tag,
        "clip": v.clip,
        "convention": clip.convention,
        "window_s": [round(start, 3), round(duration, 3)],
        "speed": v.speed,
        "motion": "on_spot" if v.on_spot else "moving",
        "num_frames": n,
        "fps": fps,
        "image_size": [int(W), int(H)],
        "azimuth_deg": round(float(v.azimuth), 2),
        "wall_distance_m": round(wall, 3),
        "camera_height_m": round(float(v.camera_height), 3),
        "camera_distance_m": round(float(v.camera_distance), 3),
        "plate": bool(v.plate),
        "clutter": v.clutter,
        "background_clutter": int(v.background_clutter),
        "clothing": v.clothing,
        "light": [round(float(x), 3) for x in v.light],
        "noise_sigma": round(float(v.noise_sigma), 3),
        "jpeg_quality": v.jpeg_quality,
        "motion_blur": bool(blur is not None),
        "shape": shape.to_dict(),
        "seed": int(v.seed),
        **extra,
        "render_seconds": round(time.perf_counter() - t0, 3),
    }
    (out / "synth.json").write_text(json.dumps(info, indent=2) + "\n", encoding="utf-8")
    log.info("%s: %d frames %dx%d in %.1f s", out, n, W, H, info["render_seconds"])
    return info


def _take(clip: MocapClip, idx: np.ndarray) -> MocapClip:
    shift = None if clip.shift is None else clip.shift[idx]
    return replace(
        clip,
        positions=clip.positions[idx],
        rotations=clip.rotations[idx],
        standard=clip.standard[idx],
        shift=shift,
    )


def _cut(clip: MocapClip, n: int) -> MocapClip:
    return _take(clip, np.arange(min(n, len(clip))))


def _pad(clip: MocapClip, n: int) -> MocapClip:
    """Exactly ``n`` frames: cut, or hold the last frame."""
    return _take(clip, np.minimum(np.arange(n), len(clip) - 1))


def _repeat(fig: FigureSequence, s: int) -> FigureSequence:
    """Every frame ``s`` times (a figure without motion blur among blurred ones)."""
    r = lambda x: np.repeat(x, s, axis=0)  # noqa: E731
    return replace(fig, cap_a=r(fig.cap_a), cap_b=r(fig.cap_b), cap_ref=r(fig.cap_ref),
                   ell_center=r(fig.ell_center), ell_rotation=r(fig.ell_rotation))  # fmt: skip


def find_bvh_dir(path: str | Path | None = "auto") -> Path:
    """The folder of the BVH clips (``"auto"``: ``../shared/data/bvh`` next to the repository)."""
    if path is not None and str(path) != "auto":
        p = Path(path).expanduser()
        if not p.is_dir():
            raise FileNotFoundError(f"BVH folder {p} not found")
        return p
    repo = Path(__file__).resolve().parents[2]
    for cand in (repo.parent / "shared" / "data" / "bvh", repo / "shared" / "data" / "bvh"):
        if cand.is_dir():
            return cand
    raise FileNotFoundError("no BVH folder found at ../shared/data/bvh; pass bvh_dir")


def write_mocap_suite(
    out_dir: str | Path,
    seed: int = 0,
    *,
    bvh_dir: str | Path | None = "auto",
    fps: float = 25.0,
    only: Sequence[str] | None = None,
    max_frames: int | None = None,
    blur_samples: int = 3,
    progress: bool = True,
    overwrite: bool = False,
) -> list[Path]:
    """Render the mocap suite: ``out_dir/dev/<name>/``, ``out_dir/test/<name>/`` and
    ``out_dir/suite.json``.

    Args:
        out_dir: the suite directory.
        seed: the suite seed (every variant's appearance derives from it and its name).
        bvh_dir: the BVH folder (see :func:`find_bvh_dir`).
        fps: frame rate of every sequence.
        only: render only these sequences (names, or ``split/name``); ``suite.json`` still
            lists only what was rendered.
        max_frames: cut every sequence to this many frames (quick tests).
        blur_samples: sub-frames of motion blur.
        progress: progress bars.
        overwrite: replace existing sequences.

    Returns:
        The sequence directories written.
    """
    out = Path(out_dir)
    src = find_bvh_dir(bvh_dir)
    plan = suite_plan(seed)
    if only is not None:
        want = set(only)
        plan = [v for v in plan if v.name in want or f"{v.split}/{v.name}" in want]
        if not plan:
            raise KeyError(f"no sequence of the plan matches only={list(only)}")
    clips = {s: {v.clip for v in suite_plan(seed) if v.split == s} for s in ("dev", "test")}
    both = clips["dev"] & clips["test"]
    if both:
        raise ValueError(f"clips in both dev and test: {sorted(both)}")
    written, index = [], []
    t0 = time.perf_counter()
    for v in plan:
        p = out / v.split / v.name
        info = render_mocap_sequence(
            p, v, src, fps=fps, max_frames=max_frames, blur_samples=blur_samples,
            progress=progress, overwrite=overwrite,
        )  # fmt: skip
        written.append(p)
        index.append({"path": f"{v.split}/{v.name}", **{k: info[k] for k in (
            "name", "split", "tag", "clip", "motion", "speed", "window_s", "num_frames",
            "image_size", "azimuth_deg", "camera_height_m", "plate", "clutter", "clothing",
            "jpeg_quality", "motion_blur")}})  # fmt: skip
    suite = {
        "generator": GENERATOR_VERSION,
        "seed": int(seed),
        "fps": fps,
        "tags": list(TAGS),
        "splits": {s: sorted(c) for s, c in clips.items()},
        "render_seconds": round(time.perf_counter() - t0, 1),
        "sequences": index,
    }
    out.mkdir(parents=True, exist_ok=True)
    (out / "suite.json").write_text(json.dumps(suite, indent=2) + "\n", encoding="utf-8")
    return written


__all__ = [
    "DEV_CLIPS",
    "GENERATOR_VERSION",
    "TAGS",
    "TEST_CLIPS",
    "MocapVariant",
    "active_window",
    "find_bvh_dir",
    "render_mocap_sequence",
    "suite_plan",
    "write_mocap_suite",
]
