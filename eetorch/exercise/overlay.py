"""The overlay the patient sees: the live frame with the exercise's feedback drawn on it.

:func:`draw_feedback` draws one :class:`~eetorch.exercise.live.LiveFrame` (the skeleton, the
exercise's angle and its dial against the prescription's target, the repetition count, the
last range of motion, the reliability cue, the latency) on its frame; ``python -m
eetorch.live`` shows it in a window or records it (:func:`eetorch.exercise.live.run_live`).
It knows the exercise (the catalogue's carriers and unit, the prescription, the chair-stand
clock), so it belongs to the clinical layer; the stick figure itself is
:func:`eetorch.viz.draw_skeleton`.

Shapes: ``(H, W, 3)`` uint8 RGB frames.
"""

from __future__ import annotations

import numpy as np
import torch

from eetorch.catalogue import Exercise
from eetorch.exercise.chair_stand import live_text
from eetorch.exercise.prescription import Prescription, default_prescription
from eetorch.exercise.reliability import ARM_JOINTS, FLAGS

__all__ = ["draw_feedback"]

_CUES = {
    "no_person": "Step into the picture",
    "out_of_frame": "Move back: you are leaving the picture",
    "l_arm_lost": "Left arm not seen",
    "r_arm_lost": "Right arm not seen",
    "l_forearm_lost": "Left hand not seen",
    "r_forearm_lost": "Right hand not seen",
    "l_leg_lost": "Left leg not seen",
    "r_leg_lost": "Right leg not seen",
    "low_confidence": "Hard to see you: more light, face the camera",
    "depth_flip": "Unsure whether the arm is in front or behind",
}
"""The cue of each flag (:data:`~eetorch.exercise.reliability.FLAGS`), in words."""

_GREEN, _ORANGE, _RED, _WHITE, _GREY = (
    (0, 220, 0),
    (255, 160, 0),
    (230, 40, 40),
    (255, 255, 255),
    (90, 90, 90),
)


def _text(img, s: str, org, scale: float, color, thick: int = 1) -> None:
    """Text on a dark box (readable on any background)."""
    import cv2

    (w, h), base = cv2.getTextSize(s, cv2.FONT_HERSHEY_SIMPLEX, scale, thick)
    x, y = org
    cv2.rectangle(img, (x - 2, y - h - 2), (x + w + 2, y + base), (0, 0, 0), -1)
    cv2.putText(img, s, org, cv2.FONT_HERSHEY_SIMPLEX, scale, color, thick, cv2.LINE_AA)


def _dial(
    img, centre, radius: int, value: float, target: float | None, tolerance: float, top: float
):
    """A half-circle gauge: the current angle's arc, the target's tick (degrees, 0..``top``;
    ``target`` ``None``: no tick, the arc green)."""
    import cv2

    def at(deg: float) -> tuple[int, int]:  # 0 at the left end, ``top`` at the right
        a = np.pi * (1.0 - float(np.clip(deg / top, 0.0, 1.0)))
        return int(centre[0] + radius * np.cos(a)), int(centre[1] - radius * np.sin(a))

    th = max(2, radius // 6)
    cv2.ellipse(img, centre, (radius, radius), 0, 180, 360, _GREY, th, cv2.LINE_AA)
    if np.isfinite(value):
        end = 180 + 180 * float(np.clip(value / top, 0.0, 1.0))
        col = _GREEN if target is None or value >= target - tolerance else _ORANGE
        cv2.ellipse(img, centre, (radius, radius), 0, 180, end, col, th, cv2.LINE_AA)
        cv2.line(img, centre, at(value), _WHITE, max(1, th // 2), cv2.LINE_AA)
    if target is None:
        return
    x, y = at(target)
    cx, cy = centre
    cv2.line(
        img, (x, y), (int(cx + 1.25 * (x - cx)), int(cy + 1.25 * (y - cy))), _RED, th, cv2.LINE_AA
    )


def draw_feedback(
    frame: np.ndarray,
    out,
    camera,
    exercise: Exercise,
    prescription: Prescription | None = None,
    *,
    mirror: bool = False,
    fps: float | None = None,
) -> np.ndarray:
    """The overlay the patient sees.

    The skeleton (an unsure arm in orange), the exercise's angle as a number and a dial
    against the target, the repetition count against the prescription (and how many were
    unsure), the last repetition's range of motion against the target, a cue when an arm is
    lost or the person leaves the picture (else, in smaller type, where to stand when the
    bend is towards the camera: :attr:`~eetorch.exercise.live.LiveFrame.hint`), and the
    latency in the corner. A ``?`` marks an angle the tracker is unsure of.

    Args:
        frame: RGB ``(H, W, 3)`` uint8, as tracked (not modified).
        out: this frame's :class:`~eetorch.exercise.live.LiveFrame`.
        camera: the tracking camera.
        exercise: the exercise.
        prescription: the prescription (target, tolerance, repetitions); default the
            catalogue's.
        mirror: show the image mirrored (as a mirror does for the patient); the numbers,
            and which arm is called left, stay the subject's own.
        fps: the loop's frame rate to show beside the latency.

    Returns:
        The annotated RGB image.
    """
    import cv2

    from eetorch.viz import draw_skeleton

    p = prescription or default_prescription(exercise.name)
    img = np.ascontiguousarray(frame[:, ::-1] if mirror else frame).copy()
    H, W = img.shape[:2]
    uv = camera.project(torch.as_tensor(out.joints[None], dtype=camera.K.dtype)).numpy()[0]
    if mirror:
        uv[:, 0] = (W - 1) - uv[:, 0]
    draw_skeleton(img, uv, _GREEN)
    th = max(1, W // 200)
    for s in "lr":  # the unseen part of an arm in orange: all of it, or the forearm
        whole, fore = f"{s}_arm_lost" in out.flags, f"{s}_forearm_lost" in out.flags
        if (whole or fore) and np.isfinite(uv).all():
            a, b, c = (tuple(int(round(v)) for v in uv[j]) for j in ARM_JOINTS[s])
            if whole:
                cv2.line(img, a, b, _ORANGE, th + 1, cv2.LINE_AA)
            cv2.line(img, b, c, _ORANGE, th + 1, cv2.LINE_AA)
    s = max(0.45, W / 700)
    line = int(30 * s)
    cv2.rectangle(img, (0, 0), (W, int(2.3 * line)), (0, 0, 0), -1)
    reps = f"reps {out.count}/{p.repetitions}"
    if out.unsure_count:
        reps += f" ({out.unsure_count}?)"
    _text(img, f"{exercise.name.replace('_', ' ')}   {reps}", (6, int(0.9 * line)), s, _WHITE)
    parts = []
    for name in exercise.carriers():
        v = out.angles.get(name, float("nan"))
        side = {"l": "left ", "r": "right "}.get(name[0], "") if name[:2] in ("l_", "r_") else ""
        mark = "?" if name in out.unsure else ""
        parts.append(f"{side}{'--' if not np.isfinite(v) else f'{v:.0f}'}{mark}")
    col = _ORANGE if out.unsure else (255, 255, 0)
    unit = "" if exercise.unit == "deg" else f" {exercise.unit}"
    clock = ""
    if exercise.mode == "whole":  # the chair-stand tests' clock
        clock = "   " + live_text(out.clock_s, out.stands_s)
    _text(img, "  ".join(parts) + f"   target {p.target_angle:.0f}{unit}{clock}",
          (6, int(1.9 * line)), s, col)  # fmt: skip
    # the dial with the angle in it, and the last range of motion against the prescription
    r = max(24, int(min(W, H) / 7))
    centre = (W - r - 10, H - int(0.5 * line) - 4)
    top = max(180.0, 1.1 * p.target_angle) if exercise.unit == "deg" else 120.0  # cm
    # a target judged by the range of motion (a whole-body rise, a squat's drop) is not a level
    # of the dial: no tick
    tick = None if exercise.judged_by_rom else p.target_angle
    _dial(img, centre, r, out.carrier, tick, p.tolerance, top)
    val = "--" if not np.isfinite(out.carrier) else f"{out.carrier:.0f}{'?' if out.unsure else ''}"
    big = 1.3 * s
    tw = cv2.getTextSize(val, cv2.FONT_HERSHEY_SIMPLEX, big, 2)[0][0]
    _text(img, val, (centre[0] - tw // 2, centre[1] - int(0.12 * r)), big, col, 2)
    if out.last_rom is not None:
        ok = out.last_rom >= p.target_angle - p.tolerance
        txt = f"last ROM {out.last_rom:.0f}/{p.target_angle:.0f}{unit}"
        tw = cv2.getTextSize(txt, cv2.FONT_HERSHEY_SIMPLEX, 0.8 * s, 1)[0][0]
        _text(img, txt, (W - tw - 6, centre[1] - r - 8), 0.8 * s, _GREEN if ok else _ORANGE)
    if out.new_repetition:
        cv2.circle(img, (W - 14, int(0.9 * line)), max(5, line // 4), _GREEN, -1)
    # the latency in the corner
    lat = f"latency {1e3 * out.latency_s:.0f} ms" + (f"  {fps:.1f} fps" if fps else "")
    if out.dropped:
        lat += f"  dropped {out.dropped}"
    _text(img, lat, (6, H - 8), 0.8 * s, _WHITE)
    # the cue: the first flag that matters, big, in the middle; else where to stand (a hand
    # out of the picture matters only where the exercise reads the forearm: its angle unsure)
    cue = next((_CUES[f] for f in FLAGS if f in out.flags
                and (not f.endswith("_forearm_lost") or out.unsure)), None)  # fmt: skip
    if cue is None and out.hint:
        cs = min(
            0.8 * s,
            0.9 * W / max(1, cv2.getTextSize(out.hint, cv2.FONT_HERSHEY_SIMPLEX, 1, 1)[0][0]),
        )
        _text(img, out.hint, (6, int(2.3 * line) + int(1.4 * line)), cs, _ORANGE)
    if cue is not None:
        cs = min(
            1.1 * s, 0.9 * W / max(1, cv2.getTextSize(cue, cv2.FONT_HERSHEY_SIMPLEX, 1, 2)[0][0])
        )
        size = cv2.getTextSize(cue, cv2.FONT_HERSHEY_SIMPLEX, cs, 2)[0]
        x0, y0 = max(0, (W - size[0]) // 2 - 8), H // 2 - size[1]
        cv2.rectangle(img, (x0, y0 - 8), (min(W, x0 + size[0] + 16), y0 + size[1] + 8), _RED, -1)
        _text(img, cue, (x0 + 8, y0 + size[1]), cs, _WHITE, 2)
    if not out.reliability:
        _text(
            img,
            "no detector: no reliability marks",
            (6, int(2.3 * line) + int(0.6 * line)),
            0.6 * s,
            _GREY,
        )
    return img
