"""The rendered person: a volumetric figure (capsules and ellipsoids) driven by the body model.

This is deliberately a different model from the tracker's: solid primitives of human
dimensions instead of Gaussian limb apertures, a chest-wide torso, a pelvis and legs. The
upper body follows the kinematic tree exactly (every standard joint lies inside the solid
figure); the legs stand in a fixed pose, hips at ``+-hip_offset`` along the pelvis frame's
``y`` axis and straight legs down to the floor ``z = 0``, feet pointing where the pelvis
faces.

Texture reference vectors (``Body3D.cap_ref``) are the ``x`` axes of the body model's frames
(forward in the zero pose), so patterns turn with the limbs, also about their own axes.

Letters: ``T`` frames, ``N`` capsules, ``M`` ellipsoids, ``D`` joint angles.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from eetorch.body.model import BodyModel
from eetorch.synth.render import Body3D
from eetorch.synth.scene import PART_IDS


@dataclass(frozen=True)
class FigureShape:
    """Dimensions of the figure in metres, for a subject with a 0.5 m spine.

    Everything but the arm and leg radii and the hand is scaled by the subject's spine
    length over 0.5 (clipped to ``[0.8, 1.2]``).

    Attributes:
        chest_radius, chest_offset: radius of the two chest capsules and their axes' offset
            to either side of the spine (chest about 0.28 m wide, 0.18 m deep).
        waist_radius, waist_offset: the same for the two waist capsules.
        pelvis_radius, pelvis_offset: the transverse pelvis capsule.
        shoulder_radius, shoulder_reach: the capsule across the shoulders, reaching this
            fraction of the way from the thorax to each shoulder joint.
        neck_radius: neck capsule (thorax to the base of the skull).
        head_axes: semi-axes of the head ellipsoid (face direction, width, crown), centred
            at the ``head`` joint and turning with the skull; the crown semi-axis is at
            least the model's ``head_top`` bone.
        upper_arm_radius, forearm_radius: arm capsules.
        hand_width, hand_thickness: semi-axes of the hand ellipsoid across the hand; along
            it the ellipsoid spans the model's wrist -> hand-tip segment.
        hip_offset: hip joints along the pelvis frame's ``y`` axis.
        thigh_radius, shin_radius: leg capsules.
        ankle_height: height of the ankle joints above the floor.
        foot_back, foot_front, foot_radius: foot capsule from the heel to the toes.
        nose: a nose (a small skin ellipsoid on the face, part ``neck``), so that the face has
            a profile as well as the painted features of the ``face`` pattern.
    """

    chest_radius: float = 0.088
    chest_offset: float = 0.05
    waist_radius: float = 0.092
    waist_offset: float = 0.05
    pelvis_radius: float = 0.1
    pelvis_offset: float = 0.07
    shoulder_radius: float = 0.055
    shoulder_reach: float = 0.75
    neck_radius: float = 0.052
    head_axes: tuple[float, float, float] = (0.1, 0.08, 0.115)
    upper_arm_radius: float = 0.046
    forearm_radius: float = 0.037
    hand_width: float = 0.042
    hand_thickness: float = 0.018
    hip_offset: float = 0.09
    thigh_radius: float = 0.07
    shin_radius: float = 0.05
    ankle_height: float = 0.08
    foot_back: float = 0.05
    foot_front: float = 0.17
    foot_radius: float = 0.04
    nose: bool = False


@dataclass(frozen=True)
class FigureSequence:
    """The figure in every frame (numpy float64, world coordinates).

    Attributes:
        cap_a, cap_b: capsule end points ``(T, N, 3)``.
        cap_radius: ``(N,)``.
        cap_part: part ids ``(N,)`` (:data:`eetorch.synth.scene.PART_IDS`).
        cap_ref: texture reference vectors ``(T, N, 3)``.
        cap_names: ``(N,)`` names of the capsules (e.g. ``"l_upper_arm"``, ``"torso_l"``).
        ell_center: ``(T, M, 3)``; ell_rotation: ``(T, M, 3, 3)``; ell_axes: ``(M, 3)``;
        ell_part: ``(M,)``; ell_names: ``(M,)``.
    """

    cap_a: np.ndarray
    cap_b: np.ndarray
    cap_radius: np.ndarray
    cap_part: np.ndarray
    cap_ref: np.ndarray
    cap_names: tuple[str, ...]
    ell_center: np.ndarray
    ell_rotation: np.ndarray
    ell_axes: np.ndarray
    ell_part: np.ndarray
    ell_names: tuple[str, ...]

    def __len__(self) -> int:
        return int(self.cap_a.shape[0])

    def frame(self, i: int) -> Body3D:
        """The :class:`Body3D` of frame ``i``."""
        return Body3D(
            self.cap_a[i],
            self.cap_b[i],
            self.cap_radius,
            self.cap_part,
            self.cap_ref[i],
            self.ell_center[i],
            self.ell_rotation[i],
            self.ell_axes,
            self.ell_part,
        )

    def bounding_points(self) -> tuple[np.ndarray, np.ndarray]:
        """Points and radii whose spheres hold the figure.

        Returns:
            ``points (T, 2N + M, 3)`` (capsule ends, ellipsoid centres) and ``radii (2N + M,)``.
        """
        pts = np.concatenate([self.cap_a, self.cap_b, self.ell_center], axis=1)
        r = np.concatenate([self.cap_radius, self.cap_radius, self.ell_axes.max(-1)])
        return pts, r


def _frames(body: BodyModel) -> dict[str, int]:
    f2i = body.chain.frame_to_idx
    return {(k[: -len("_frame")] if k.endswith("_frame") else k): v for k, v in f2i.items()}


def _unit(v: np.ndarray, fallback=(1.0, 0.0, 0.0)) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.where(n > 1e-9, v / np.maximum(n, 1e-300), np.asarray(fallback, dtype=np.float64))


def build_figure(
    body: BodyModel, theta: Tensor, shape: FigureShape | None = None
) -> FigureSequence:
    """The rendered person for joint angles ``theta (T, D)`` of ``body``.

    Args:
        body: the body model (its bone lengths set the figure's proportions).
        theta: joint angles ``(T, D)``.
        shape: dimensions (default :class:`FigureShape`).

    Returns:
        A :class:`FigureSequence` of ``T`` frames.
    """
    if theta.ndim != 2 or theta.shape[1] != body.dof:
        raise ValueError(f"theta must be (T, {body.dof}), got {tuple(theta.shape)}")
    sh = shape or FigureShape()
    with torch.no_grad():
        tf = body.transforms(theta).detach().cpu().to(torch.float64).numpy()  # (F, T, 4, 4)
    fi = _frames(body)

    def pos(name: str) -> np.ndarray:
        return tf[fi[name], :, :3, 3]

    def rot(name: str) -> np.ndarray:
        return tf[fi[name], :, :3, :3]

    def at(name: str, offset) -> np.ndarray:
        """World point of ``offset (3,)`` in frame ``name`` -> ``(T, 3)``."""
        return pos(name) + rot(name) @ np.asarray(offset, dtype=np.float64)

    def x_axis(name: str) -> np.ndarray:
        return rot(name)[:, :, 0]

    bones = body.bones
    s = float(np.clip(bones.spine / 0.5, 0.8, 1.2))
    n = body.spine_segments
    spine = ["pelvis", *[f"spine_{k}" for k in range(1, n)], "thorax"]
    lo, hi = spine[int(round(0.4 * n))], spine[int(round(0.6 * n))]
    T = theta.shape[0]

    caps: list[tuple[str, np.ndarray, np.ndarray, float, str, np.ndarray]] = []

    def cap(name, a, b, r, part, ref):
        caps.append((name, a, b, float(r), part, np.broadcast_to(ref, (T, 3))))

    co, wo, po = sh.chest_offset * s, sh.waist_offset * s, sh.pelvis_offset * s
    for side, sg in (("l", 1.0), ("r", -1.0)):
        cap(
            f"torso_{side}",
            at(lo, (0.0, sg * co, 0.0)),
            at("thorax", (0.0, sg * co, -0.07 * s)),
            sh.chest_radius * s,
            "torso",
            x_axis("thorax"),
        )
        cap(
            f"waist_{side}",
            at("pelvis", (0.0, sg * wo, 0.06 * s)),
            at(hi, (0.0, sg * wo, 0.0)),
            sh.waist_radius * s,
            "torso",
            x_axis("pelvis"),
        )
    cap(
        "pelvis",
        at("pelvis", (0.0, po, -0.02 * s)),
        at("pelvis", (0.0, -po, -0.02 * s)),
        sh.pelvis_radius * s,
        "pelvis",
        x_axis("pelvis"),
    )
    th = pos("thorax")
    drop = rot("thorax") @ np.array([0.0, 0.0, -0.015 * s])
    k = sh.shoulder_reach
    cap(
        "shoulders",
        th + k * (pos("l_shoulder") - th) + drop,
        th + k * (pos("r_shoulder") - th) + drop,
        sh.shoulder_radius * s,
        "shoulders",
        x_axis("thorax"),
    )
    cap("neck", th, pos("neck"), sh.neck_radius * s, "neck", x_axis("neck"))
    for side in ("l", "r"):
        cap(
            f"{side}_upper_arm",
            pos(f"{side}_shoulder"),
            pos(f"{side}_elbow"),
            sh.upper_arm_radius,
            f"{side}_upper_arm",
            x_axis(f"{side}_elbow"),  # the frame of the elbow point is the upper arm's
        )
        cap(
            f"{side}_forearm",
            pos(f"{side}_elbow"),
            pos(f"{side}_wrist"),
            sh.forearm_radius,
            f"{side}_forearm",
            x_axis(f"{side}_wrist"),
        )

    # legs: fixed standing pose below the hips, feet on the floor
    fwd = x_axis("pelvis").copy()
    fwd[:, 2] = 0.0
    fwd = _unit(fwd)
    for side, sg in (("l", 1.0), ("r", -1.0)):
        hip = at("pelvis", (0.0, sg * sh.hip_offset * s, 0.0))
        ankle = hip.copy()
        ankle[:, 2] = sh.ankle_height
        knee = 0.5 * (hip + ankle) + 0.01 * fwd
        leg_ref = x_axis("pelvis")
        cap(f"{side}_thigh", hip, knee, sh.thigh_radius, f"{side}_thigh", leg_ref)
        cap(f"{side}_shin", knee, ankle, sh.shin_radius, f"{side}_shin", leg_ref)
        heel = ankle - sh.foot_back * fwd
        toe = ankle + sh.foot_front * fwd
        heel[:, 2] = toe[:, 2] = sh.foot_radius
        cap(f"{side}_foot", heel, toe, sh.foot_radius, f"{side}_foot", np.array([0.0, 0.0, 1.0]))

    ells: list[tuple[str, np.ndarray, np.ndarray, np.ndarray, str]] = []
    head_axes = np.asarray(sh.head_axes) * s
    head_axes[2] = max(head_axes[2], bones.head_top + 0.005)  # reach the model's crown
    ells.append(("head", pos("head"), rot("head"), head_axes, "head"))
    if sh.nose:  # on the face (local +x), below the eyes
        nose_at = at("head", (0.9 * head_axes[0], 0.0, -0.12 * head_axes[2]))
        ells.append(("nose", nose_at, rot("head"), np.array([0.025, 0.013, 0.024]) * s, "neck"))
    for side in ("l", "r"):
        length = float(getattr(bones, f"{side}_hand"))
        ells.append(
            (
                f"{side}_hand",
                at(f"{side}_hand", (0.0, 0.0, 0.5 * length)),  # half-way back to the wrist
                rot(f"{side}_hand"),
                np.array([sh.hand_width, sh.hand_thickness, 0.5 * length + 0.01]),
                f"{side}_hand",
            )
        )

    return FigureSequence(
        cap_a=np.stack([c[1] for c in caps], axis=1),
        cap_b=np.stack([c[2] for c in caps], axis=1),
        cap_radius=np.array([c[3] for c in caps]),
        cap_part=np.array([PART_IDS[c[4]] for c in caps], dtype=np.int64),
        cap_ref=np.stack([c[5] for c in caps], axis=1),
        cap_names=tuple(c[0] for c in caps),
        ell_center=np.stack([e[1] for e in ells], axis=1),
        ell_rotation=np.stack([e[2] for e in ells], axis=1),
        ell_axes=np.stack([e[3] for e in ells]),
        ell_part=np.array([PART_IDS[e[4]] for e in ells], dtype=np.int64),
        ell_names=tuple(e[0] for e in ells),
    )


__all__ = ["FigureSequence", "FigureShape", "build_figure"]
