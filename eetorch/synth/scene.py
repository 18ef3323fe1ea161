"""Scene of the synthetic benchmark: body-part ids, materials, lighting and the background.

Everything here is deterministic from an explicit seed. The renderer (``render.py``) looks
materials up by integer part id; :data:`PART_IDS` gives the canonical ids that
:func:`default_materials` dresses, but any id with a :class:`Material` may be used.

Pattern coordinates are attached to the body (see :func:`eetorch.synth.render.render_frame`):

- capsule: ``s`` metres along the axis from ``a`` towards ``b`` and the angle ``phi`` in
  ``[0, 2 pi)`` around the axis, measured from the capsule's reference vector;
- ellipsoid: ``q = rotation.T @ (X - centre)``, metres in the ellipsoid's own frame.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import cv2
import numpy as np

PATTERNS: tuple[str, ...] = ("solid", "stripes", "checker", "dots", "hair", "face")
"""Known patterns. ``stripes``: bands across the capsule axis (ellipsoid: across local ``z``),
``checker``: checkerboard in ``(s, phi)`` (ellipsoid: a 3-D checkerboard), ``dots``: round dots
on a square lattice, ``hair``: ellipsoids only (a capsule shows its base colour), pattern colour
on the top (local ``+z``) and back (local ``-x``) of the ellipsoid, whose local ``+x`` is the
direction the face looks at and ``+z`` the crown; ``face``: ``hair`` plus eyes, brows and a
mouth in the pattern colour on the front (``+x``), so that a head turn can be seen."""

PART_IDS: dict[str, int] = {
    "torso": 0,
    "pelvis": 1,
    "neck": 2,
    "head": 3,
    "l_upper_arm": 4,
    "r_upper_arm": 5,
    "l_forearm": 6,
    "r_forearm": 7,
    "l_hand": 8,
    "r_hand": 9,
    "l_thigh": 10,
    "r_thigh": 11,
    "l_shin": 12,
    "r_shin": 13,
    "l_foot": 14,
    "r_foot": 15,
    "shoulders": 16,
}
"""Canonical body-part ids (labels in the rendered label map; ``-1`` is background)."""

DEFAULT_LIGHT_DIR: tuple[float, float, float] = (0.3, -0.6, 0.74)
"""World direction *towards* the light (normalised by the renderer): above, slightly to the
side, and from the ``-y`` side where the default camera of the sequence format stands."""


@dataclass(frozen=True)
class Material:
    """Surface material of one body part.

    Attributes:
        base: RGB base colour, three values in ``[0, 255]``.
        pattern: one of :data:`PATTERNS`.
        pattern_color: RGB colour of the pattern, three values in ``[0, 255]``.
        scale: pattern period in metres (stripe/cell width; for ``dots`` the lattice spacing).
    """

    base: tuple[int, int, int]
    pattern: str = "solid"
    pattern_color: tuple[int, int, int] = (0, 0, 0)
    scale: float = 0.05

    def __post_init__(self) -> None:
        if self.pattern not in PATTERNS:
            raise ValueError(f"pattern must be one of {PATTERNS}, got {self.pattern!r}")
        for name in ("base", "pattern_color"):
            c = np.asarray(getattr(self, name))
            if c.shape != (3,) or np.any(c < 0) or np.any(c > 255):
                raise ValueError(f"{name} must be 3 values in [0, 255], got {getattr(self, name)}")
        if not self.scale > 0:
            raise ValueError(f"scale must be positive, got {self.scale}")


_SHIRTS = [  # (base, stripe colour): strongly saturated pairs
    ((210, 25, 35), (25, 70, 215)),
    ((20, 150, 60), (240, 200, 10)),
    ((230, 110, 0), (120, 20, 170)),
    ((10, 120, 210), (235, 30, 120)),
    ((200, 20, 150), (20, 190, 190)),
]
_SKINS = [(224, 178, 150), (198, 146, 112), (160, 112, 82), (236, 196, 170), (120, 84, 62)]
_HAIRS = [(40, 28, 20), (70, 45, 25), (25, 25, 28), (110, 80, 45)]
_TROUSERS = [(38, 58, 105), (30, 42, 80), (55, 55, 60), (70, 60, 40)]


def _dress(
    shirt: Material,
    skin: Material,
    head: Material,
    forearms: Material,
    trousers: Material,
    shoes: Material,
) -> dict[str, Material]:
    """Part name (:data:`PART_IDS`) -> material: the shirt on the torso, shoulders and upper
    arms, skin on the neck and hands, the trousers on the pelvis, thighs and shins."""
    return {
        "torso": shirt,
        "shoulders": shirt,
        "l_upper_arm": shirt,
        "r_upper_arm": shirt,
        "neck": skin,
        "head": head,
        "l_forearm": forearms,
        "r_forearm": forearms,
        "l_hand": skin,
        "r_hand": skin,
        "pelvis": trousers,
        "l_thigh": trousers,
        "r_thigh": trousers,
        "l_shin": trousers,
        "r_shin": trousers,
        "l_foot": shoes,
        "r_foot": shoes,
    }


def default_materials(seed: int = 0, face: bool = False) -> dict[int, Material]:
    """A wardrobe for the parts of :data:`PART_IDS`, chosen deterministically from ``seed``.

    A shirt of strongly saturated stripes (torso, shoulders, upper-arm sleeves, same fabric),
    skin of low-to-medium saturation (neck, forearms, hands, head with dark hair on top and
    back), trousers of another colour (pelvis, thighs, shins) and dark shoes.

    Args:
        seed: selects shirt, skin, hair and trouser colours and the stripe width.
        face: eyes, brows and a mouth on the head (the ``face`` pattern) besides the hair.

    Returns:
        ``{part id: Material}`` for every id in :data:`PART_IDS`.
    """
    rng = np.random.default_rng(seed)
    shirt_base, shirt_stripe = _SHIRTS[rng.integers(len(_SHIRTS))]
    skin = _SKINS[rng.integers(len(_SKINS))]
    hair = _HAIRS[rng.integers(len(_HAIRS))]
    trousers = _TROUSERS[rng.integers(len(_TROUSERS))]
    stripe = float(rng.uniform(0.035, 0.06))
    shirt = Material(shirt_base, "stripes", shirt_stripe, stripe)
    skin_m = Material(skin)
    trousers_m = Material(trousers)
    shoes = Material((35, 30, 30))
    head = Material(skin, "face" if face else "hair", hair, 0.05)
    by_name = _dress(shirt, skin_m, head, skin_m, trousers_m, shoes)
    return {PART_IDS[k]: v for k, v in by_name.items()}


CLOTHING: tuple[str, ...] = ("striped", "plain", "low_contrast")
"""Clothing styles of :func:`wardrobe`."""


def wardrobe(
    seed: int = 0,
    clothing: str = "striped",
    skin: int | None = None,
    reference: tuple[float, float, float] | None = None,
    part_offset: int = 0,
) -> dict[int, Material]:
    """Clothing of the mocap suite's people, deterministic from ``seed``.

    Args:
        seed: colours, stripe width.
        clothing: ``"striped"`` (saturated stripes, like :func:`default_materials`),
            ``"plain"`` (one saturated or muted shirt colour) or ``"low_contrast"`` (shirt and
            trousers close to ``reference``, e.g. the wall colour behind the person).
        skin: index into the skin tones (``None``: from the seed).
        reference: RGB colour for ``"low_contrast"`` (default a beige grey).
        part_offset: added to every part id of :data:`PART_IDS` (a second person).

    Returns:
        ``{part id: Material}``.
    """
    if clothing not in CLOTHING:
        raise ValueError(f"clothing must be one of {CLOTHING}, got {clothing!r}")
    rng = np.random.default_rng([int(seed), 31])
    skin_c = _SKINS[int(rng.integers(len(_SKINS))) if skin is None else int(skin) % len(_SKINS)]
    hair = _HAIRS[rng.integers(len(_HAIRS))]
    shoes = Material(tuple(int(v) for v in rng.integers(20, 70, 3)))
    if clothing == "striped":
        base, stripe = _SHIRTS[rng.integers(len(_SHIRTS))]
        shirt = Material(base, "stripes", stripe, float(rng.uniform(0.035, 0.07)))
        trousers = Material(_TROUSERS[rng.integers(len(_TROUSERS))])
    elif clothing == "plain":
        plain = [(200, 30, 40), (30, 90, 180), (40, 140, 70), (230, 200, 60), (90, 60, 120),
                 (235, 235, 230), (40, 40, 45), (150, 150, 155)]  # fmt: skip
        shirt = Material(plain[rng.integers(len(plain))])
        trousers = Material(_TROUSERS[rng.integers(len(_TROUSERS))])
    else:
        ref = np.asarray(reference if reference is not None else (186, 180, 170), float)

        def near(k: float) -> tuple[int, int, int]:
            c = ref * k + rng.uniform(-10, 10, 3)
            return tuple(int(v) for v in np.clip(np.rint(c), 0, 255))

        shirt = Material(near(rng.uniform(0.92, 1.05)))
        trousers = Material(near(rng.uniform(0.75, 0.9)))
    skin_m = Material(skin_c)
    sleeve = shirt if rng.uniform() < 0.6 else skin_m  # forearms: long or short sleeves
    by_name = _dress(shirt, skin_m, Material(skin_c, "hair", hair, 0.05), sleeve, trousers, shoes)
    return {PART_IDS[k] + part_offset: v for k, v in by_name.items()}


def material_arrays(materials: Mapping[int, Material]) -> dict[str, np.ndarray]:
    """Materials as lookup arrays sorted by part id (what the renderer vectorises over).

    Returns:
        ``parts (Q,)`` int64 sorted ids, ``base (Q, 3)`` and ``pattern_color (Q, 3)`` float64
        in ``[0, 1]``, ``pattern (Q,)`` int64 index into :data:`PATTERNS`, ``scale (Q,)``.
    """
    ids = sorted(int(k) for k in materials)
    ms = [materials[i] for i in ids]
    return {
        "parts": np.asarray(ids, dtype=np.int64),
        "base": np.asarray([m.base for m in ms], dtype=np.float64).reshape(-1, 3) / 255.0,
        "pattern_color": np.asarray([m.pattern_color for m in ms], dtype=np.float64).reshape(-1, 3)
        / 255.0,
        "pattern": np.asarray([PATTERNS.index(m.pattern) for m in ms], dtype=np.int64),
        "scale": np.asarray([m.scale for m in ms], dtype=np.float64),
    }


def illumination_gain(
    frame: int | np.ndarray, amplitude: float = 0.06, period: float = 150.0, phase: float = 0.0
) -> float | np.ndarray:
    """Slow global illumination drift: ``1 + amplitude * sin(2 pi frame / period + phase)``.

    Pass the result as ``gain`` to :func:`eetorch.synth.render.render_frame`.

    Args:
        frame: frame index (or an array of indices).
        amplitude: relative gain amplitude (0.06 = +-6 %).
        period: period in frames.
        phase: phase in radians.
    """
    g = 1.0 + amplitude * np.sin(2.0 * np.pi * np.asarray(frame, dtype=np.float64) / period + phase)
    return float(g) if np.ndim(g) == 0 else g


def _smooth_noise(rng: np.random.Generator, width: int, height: int, cells: tuple[int, int]):
    """Low-frequency noise in about ``[-1, 1]``, ``(H, W)``, resolution independent in shape."""
    g = rng.uniform(-1.0, 1.0, size=(cells[1], cells[0])).astype(np.float32)
    return cv2.resize(g, (width, height), interpolation=cv2.INTER_CUBIC).astype(np.float64)


def make_background(
    width: int, height: int, seed: int = 0, clutter: int = 0, floor_row: float | None = None
) -> np.ndarray:
    """The empty static scene: a textured wall, a plank floor and furniture-like rectangles.

    The layout is in relative coordinates, so the same seed gives the same scene at any
    resolution. Colours are of low saturation so that the saturated shirt stands out (as in
    a real room), but the scene has edges and texture everywhere (gradient features).

    Args:
        width: ``W`` in pixels.
        height: ``H`` in pixels.
        seed: scene seed.
        clutter: number of extra objects (posters, plants, boxes, a rug, hanging clothes),
            many of them saturated, drawn over the room; ``0`` gives exactly the plain room.
        floor_row: where the floor meets the wall, a fraction of the image height (e.g. the
            projection of the wall's foot for a given camera); ``None``: drawn from the seed
            (0.70-0.78). Everything else is the same as without it.

    Returns:
        ``(H, W, 3)`` uint8 RGB.
    """
    if width < 8 or height < 8:
        raise ValueError(f"background must be at least 8x8 pixels, got {width}x{height}")
    rng = np.random.default_rng(seed)
    W, H = width, height
    ys = np.arange(H, dtype=np.float64)[:, None] / H
    xs = np.arange(W, dtype=np.float64)[None, :] / W

    # Wall: muted colour, vertical light gradient, faint wallpaper stripes, blotchy noise.
    wall = np.asarray(
        [(196, 188, 172), (172, 180, 184), (188, 182, 190), (180, 186, 170)][rng.integers(4)],
        dtype=np.float64,
    )
    period = rng.uniform(0.035, 0.06)
    stripes = np.cos(2 * np.pi * xs / period)
    img = np.empty((H, W, 3), dtype=np.float64)
    img[:] = wall
    img *= (1.08 - 0.2 * ys)[..., None]
    img += (5.0 * stripes + 9.0 * _smooth_noise(rng, W, H, (14, 10)))[..., None]

    # Floor: planks of slightly varying wood colour with dark seams and grain.
    floor_y = int(round(rng.uniform(0.70, 0.78) * H))
    if floor_row is not None:
        floor_y = int(round(float(np.clip(floor_row, 0.05, 0.98)) * H))
    wood = np.asarray([(150, 118, 88), (128, 112, 96), (160, 140, 112)][rng.integers(3)], float)
    n_planks = 9
    plank = np.floor(xs * n_planks + 0.35 * (ys - ys[floor_y]) * n_planks).astype(int)
    tint = rng.uniform(-14, 14, size=(n_planks * 3 + 4,))
    grain = _smooth_noise(rng, W, H, (6, 40))
    fl = wood + (tint[np.clip(plank + 2, 0, len(tint) - 1)] + 6.0 * grain)[..., None]
    seam = (np.abs(((xs + 0.35 * (ys - ys[floor_y])) * n_planks) % 1.0 - 0.5) > 0.47)[..., None]
    fl = np.where(seam, fl * 0.7, fl)
    img[floor_y:] = np.broadcast_to(fl, (H, W, 3))[floor_y:]
    skirting = max(2, H // 60)
    img[floor_y - skirting : floor_y] = (225, 222, 214)
    img[floor_y] *= 0.6

    def rect(x0, y0, x1, y1, color, border=None, thick=1):
        p0 = (int(round(x0 * W)), int(round(y0 * H)))
        p1 = (int(round(x1 * W)), int(round(y1 * H)))
        cv2.rectangle(img, p0, p1, tuple(float(c) for c in color), -1)
        if border is not None:
            cv2.rectangle(img, p0, p1, tuple(float(c) for c in border), max(1, thick * W // 320))

    fy = floor_y / H
    # A door on one side, a cabinet on the other, a framed picture, a shelf and a window.
    left = bool(rng.integers(2))
    dx0 = rng.uniform(0.03, 0.12) if left else rng.uniform(0.76, 0.85)
    rect(dx0, fy - 0.62, dx0 + 0.15, fy, (150, 140, 128), (90, 84, 78), 2)
    rect(dx0 + 0.02, fy - 0.58, dx0 + 0.13, fy - 0.34, (138, 128, 118), (100, 94, 86))
    rect(dx0 + 0.02, fy - 0.3, dx0 + 0.13, fy - 0.04, (138, 128, 118), (100, 94, 86))
    cx0 = rng.uniform(0.74, 0.8) if left else rng.uniform(0.03, 0.08)
    rect(cx0, fy - 0.26, cx0 + 0.2, fy, (112, 104, 98), (60, 56, 52), 2)
    rect(cx0 + 0.01, fy - 0.24, cx0 + 0.19, fy - 0.13, (124, 116, 108), (70, 66, 60))
    rect(cx0 + 0.01, fy - 0.11, cx0 + 0.19, fy - 0.02, (124, 116, 108), (70, 66, 60))
    px0, py0 = rng.uniform(0.22, 0.3), rng.uniform(0.06, 0.14)
    rect(px0, py0, px0 + 0.16, py0 + 0.16, (120, 118, 112), (70, 62, 55), 3)
    rect(px0 + 0.03, py0 + 0.03, px0 + 0.13, py0 + 0.13, (150, 160, 150))
    cv2.circle(
        img,
        (int((px0 + 0.08) * W), int((py0 + 0.09) * H)),
        max(2, int(0.035 * W)),
        (130, 120, 150),
        -1,
    )
    sx0 = rng.uniform(0.58, 0.66)
    rect(sx0, 0.3, sx0 + 0.18, 0.32, (110, 96, 84), (80, 70, 60))
    for i in range(5):  # books on the shelf
        bx = sx0 + 0.01 + 0.03 * i
        rect(bx, 0.3 - rng.uniform(0.05, 0.09), bx + 0.022, 0.3, rng.uniform(90, 170, 3))
    wx0 = rng.uniform(0.42, 0.5)
    rect(wx0, 0.04, wx0 + 0.12, 0.2, (205, 212, 216), (150, 150, 148), 2)
    img[int(0.04 * H) : int(0.2 * H), int((wx0 + 0.06) * W)] = (150, 150, 148)

    if clutter > 0:
        _draw_clutter(img, np.random.default_rng([int(seed), 7919]), int(clutter), fy)

    # Fine static surface texture (part of the scene, not sensor noise).
    img += rng.normal(0.0, 2.0, size=(H, W, 1))
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


_CLUTTER_COLOURS = [
    (200, 40, 40), (40, 120, 200), (230, 180, 30), (40, 150, 70), (150, 60, 160),
    (230, 120, 40), (90, 90, 90), (240, 240, 235), (30, 30, 35), (120, 200, 210),
]  # fmt: skip


def _draw_clutter(img: np.ndarray, rng: np.random.Generator, n: int, fy: float) -> None:
    """Draw ``n`` random objects into ``img`` (float, ``(H, W, 3)``) in place."""
    H, W = img.shape[:2]

    def col():
        c = np.asarray(_CLUTTER_COLOURS[rng.integers(len(_CLUTTER_COLOURS))], float)
        return tuple(float(v) for v in np.clip(c + rng.uniform(-20, 20, 3), 0, 255))

    def px(x, y):
        return int(round(x * W)), int(round(y * H))

    th = max(1, W // 320)
    for _ in range(n):
        kind = rng.integers(5)
        x0 = rng.uniform(0.0, 0.9)
        if kind == 0:  # poster with stripes or blocks
            y0 = rng.uniform(0.05, max(0.06, fy - 0.35))
            w, h = rng.uniform(0.06, 0.14), rng.uniform(0.1, 0.2)
            cv2.rectangle(img, px(x0, y0), px(x0 + w, y0 + h), col(), -1)
            for k in range(int(rng.integers(2, 6))):
                yy = y0 + h * (k + 0.5) / 6
                cv2.rectangle(img, px(x0 + 0.1 * w, yy), px(x0 + 0.9 * w, yy + h / 14), col(), -1)
        elif kind == 1:  # potted plant on the floor
            cx, base = x0 + 0.03, fy + rng.uniform(0.0, 0.08)
            cv2.rectangle(img, px(cx - 0.02, base - 0.07), px(cx + 0.02, base), col(), -1)
            for _ in range(9):
                c = (
                    float(rng.uniform(20, 70)),
                    float(rng.uniform(100, 170)),
                    float(rng.uniform(20, 70)),
                )
                r = max(2, int(rng.uniform(0.012, 0.03) * W))
                cv2.circle(
                    img, px(cx + rng.uniform(-0.04, 0.04), base - rng.uniform(0.09, 0.25)), r, c, -1
                )
        elif kind == 2:  # stacked boxes
            base, w = fy + rng.uniform(0.0, 0.1), rng.uniform(0.05, 0.1)
            for _k in range(int(rng.integers(1, 4))):
                h = rng.uniform(0.05, 0.1)
                cv2.rectangle(img, px(x0, base - h), px(x0 + w, base), col(), -1)
                cv2.rectangle(img, px(x0, base - h), px(x0 + w, base), (40.0, 35.0, 30.0), th)
                base, x0, w = base - h, x0 + rng.uniform(-0.01, 0.01), w * rng.uniform(0.7, 1.0)
        elif kind == 3:  # rug with a checker pattern on the floor
            y0 = rng.uniform(min(fy + 0.02, 0.9), 0.92)
            w, h = rng.uniform(0.15, 0.3), rng.uniform(0.04, 0.08)
            c1, c2 = col(), col()
            cells = int(rng.integers(4, 9))
            for k in range(cells):
                cv2.rectangle(img, px(x0 + w * k / cells, y0), px(x0 + w * (k + 1) / cells, y0 + h),
                              c1 if k % 2 else c2, -1)  # fmt: skip
        else:  # clothes hanging on a hook: a dark line and a coloured blob
            y0 = rng.uniform(0.15, max(0.16, fy - 0.45))
            cv2.line(img, px(x0, y0), px(x0 + 0.02, y0), (60.0, 50.0, 45.0), 2 * th)
            pts = np.array([px(x0 - 0.02, y0 + 0.02), px(x0 + 0.04, y0 + 0.02),
                            px(x0 + 0.05, y0 + rng.uniform(0.15, 0.3)), px(x0 - 0.03, y0 + 0.25)])  # fmt: skip
            cv2.fillPoly(img, [pts.astype(np.int32)], col())
