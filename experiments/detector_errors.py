"""What the tracked errors and MediaPipe's 3-D errors are made of, over tracked runs.

Reads the run directories of ``eetorch.run -m ... smoother=sequence`` (``poses.npz``,
``poses_online.npz``, ``metrics.json``) and the sequences' ground truth, and prints
(docs/notebook/root-and-heading.md, *The session smoother's root, and what the detector's errors are made of*):

1. the MPJPE without each frame's mean offset (translation only) and that offset in camera
   axes (x, y across the view, z along it);
2. the elbow-flexion error of the run and of MediaPipe's 3-D by the angle between the arm's
   bending plane and the image plane (frames with the elbow bent over 15 deg);
3. MediaPipe's 3-D elbow flexion against the truth: the slope, the correlation, by bins;
4. how often the upper arm's and forearm's depth sign is wrong (the run, MediaPipe);
5. MediaPipe's bone-direction error in its trunk axes within 45 deg of frame 0's view: as
   detected, after frame 0's correction, after the best constant rotation of the session (an
   oracle), and after frame 0's correction from a start pose turned by 5-20 deg;
6. the run against its own detector, per arm bone and frame: how much of the run's
   bone-direction error lies in frames where the detector's direction is within 15 deg of
   the truth and the run's beyond 30 (what a better use of the detector could win at most).

    python experiments/detector_errors.py outputs/multirun/dev_fit outputs/multirun/test_fit [--which poses.npz]

Analyses only: nothing here is used by the tracker.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import numpy as np  # noqa: E402
import torch  # noqa: E402

from eetorch.data import load_sequence  # noqa: E402
from eetorch.detect.mediapipe import MEDIAPIPE_LANDMARKS as LM  # noqa: E402
from eetorch.detect.sequence import sequence_keypoints  # noqa: E402
from eetorch.detect.subject import initial_region  # noqa: E402
from eetorch.energy.bones import BONES, torso_frame  # noqa: E402
from eetorch.exercise.view import bending_plane_angle  # noqa: E402
from eetorch.joints import STANDARD_JOINTS as SJ  # noqa: E402
from eetorch.metrics import evaluated_angles  # noqa: E402
from eetorch.session import pipeline  # noqa: E402

ARM_BONES = {"l_upper": 4, "r_upper": 5, "l_fore": 6, "r_fore": 7}  # indices into BONES
_A = [SJ.index(a) for a, _ in BONES]
_E = [SJ.index(e) for _, e in BONES]


def unit(x: np.ndarray) -> np.ndarray:
    return x / np.linalg.norm(x, axis=-1, keepdims=True)


def angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.degrees(np.arccos(np.clip((a * b).sum(-1), -1.0, 1.0)))


def rotation(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation taking unit ``a`` onto unit ``b`` (Rodrigues)."""
    v, c = np.cross(a, b), float(a @ b)
    K = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + K + K @ K / (1.0 + c)


def kabsch(V: np.ndarray, U: np.ndarray) -> np.ndarray:
    """The rotation ``R`` minimising ``sum |R v - u|^2`` over rows."""
    Us, _, Vh = np.linalg.svd(V.T @ U)
    d = np.sign(np.linalg.det(Vh.T @ Us.T))
    return Vh.T @ np.diag([1.0, 1.0, d]) @ Us.T


def turned(u: np.ndarray, deg: float, rng) -> np.ndarray:
    """``u`` turned by ``deg`` about a random axis normal to it."""
    a = unit(np.cross(u, rng.normal(size=3)))
    t = np.radians(deg)
    return u * np.cos(t) + np.cross(a, u) * np.sin(t) + a * (a @ u) * (1 - np.cos(t))


def load(run: Path, which: str):
    m = json.loads((run / "metrics.json").read_text())
    seq = load_sequence(m["sequence_path"])
    gt = np.load(Path(m["sequence_path"]) / "joints3d.npz")
    p = np.load(run / which)
    names = [str(n) for n in p["joint_names"]]
    G = gt["joints3d"][:, [list(map(str, gt["joint_names"])).index(n) for n in names]]
    E = p["joints3d"][: len(G)]
    kp = sequence_keypoints(
        seq,
        model_complexity=1,
        follow_subject=True,
        subject_region=initial_region(seq.camera, seq.initial_joints),
    )
    T = min(len(G), len(E), len(kp))
    return m["sequence"], seq, G[:T], E[:T], kp, T, names


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("sweeps", nargs="+", type=Path, help="multirun directories of eetorch.run")
    ap.add_argument("--which", default="poses.npz", help="poses.npz (smoothed) or poses_online.npz")
    args = ap.parse_args()
    runs = sorted(d for s in args.sweeps for d in s.iterdir() if (d / "metrics.json").is_file())
    rng = np.random.default_rng(0)
    offs, rows_plane, flex, signs, bones = [], [], [], [], {k: [] for k in range(5)}
    own = []  # 6.: (the run's, the detector's) bone-direction error per arm bone and frame
    for run in runs:
        name, seq, G, E, kp, T, names = load(run, args.which)
        R = seq.camera.R.detach().cpu().double().numpy()
        # 1. translation
        ok = np.isfinite(G).all(-1)
        d = (E - G) @ R.T
        off = np.nanmean(np.where(ok[..., None], d, np.nan), axis=1)
        err = np.nanmean(np.where(ok, np.linalg.norm(d, axis=-1), np.nan))
        aligned = np.nanmean(np.where(ok, np.linalg.norm(d - off[:, None], axis=-1), np.nan))
        offs.append([1e3 * err, 1e3 * aligned, *(1e3 * np.nanmean(np.abs(off), 0))])
        # 2.-4. the arms
        a, b = evaluated_angles(E[1:], names), evaluated_angles(G[1:], names)
        W = kp.landmarks_world[1:T]
        for sd, side in (("l", "left"), ("r", "right")):
            fl = f"{sd}_elbow_flexion"
            u = W[:, LM.index(f"{side}_elbow")] - W[:, LM.index(f"{side}_shoulder")]
            f = W[:, LM.index(f"{side}_wrist")] - W[:, LM.index(f"{side}_elbow")]
            mp = np.degrees(np.arccos(np.clip((unit(u) * unit(f)).sum(-1), -1, 1)))
            plane = bending_plane_angle(G[1:], sd, R)
            rows_plane.append(np.c_[plane, np.abs(a[fl] - b[fl]), np.abs(mp - b[fl]), b[fl]])
            flex.append(np.c_[b[fl], mp, a[fl]])
            for j0, j1, mj0, mj1 in (
                ("shoulder", "elbow", "shoulder", "elbow"),
                ("elbow", "wrist", "elbow", "wrist"),
            ):
                i0, i1 = names.index(f"{sd}_{j0}"), names.index(f"{sd}_{j1}")
                ut = unit((G[1:, i1] - G[1:, i0]) @ R.T)  # the truth, the run, MediaPipe
                ue = unit((E[1:, i1] - E[1:, i0]) @ R.T)
                um = unit(W[:, LM.index(f"{side}_{mj1}")] - W[:, LM.index(f"{side}_{mj0}")])
                signs.append((j0, np.c_[ut[:, 2], ue[:, 2], um[:, 2], np.abs(a[fl] - b[fl])]))
                own.append(np.c_[angle(ue, ut), angle(um, ut)])
        # 5. the session constant, in the detector's trunk axes
        pl = pipeline._placed(kp, seq, "the analysis", scale="bones")
        Wp = pl.joints3d[:T].copy()
        Wp[~pl.placed[:T]] = np.nan
        F = torso_frame(torch.as_tensor(Wp)).numpy()
        vt = np.einsum("tji,tbj->tbi", F, unit(Wp[:, _E] - Wp[:, _A]))
        ut = np.einsum("tji,tbj->tbi", F, unit(G[:, _E] - G[:, _A]))
        good = np.isfinite(vt).all((1, 2)) & np.isfinite(ut).all((1, 2))
        cos = (np.einsum("ij,tij->t", F[0], F) - 1) / 2
        near = good & (cos >= np.cos(np.radians(45.0)))
        near[0] = False
        if not good[0] or near.sum() < 3:
            continue
        for k, bi in enumerate(ARM_BONES.values()):
            R0 = rotation(vt[0, bi], ut[0, bi])
            Ro = kabsch(vt[near, bi], ut[near, bi])
            row = [angle(vt[near, bi], ut[near, bi]).mean(), angle(vt[near, bi] @ R0.T, ut[near, bi]).mean(),
                   angle(vt[near, bi] @ Ro.T, ut[near, bi]).mean()]  # fmt: skip
            for deg in (5, 10, 15, 20):
                e = [angle(vt[near, bi] @ rotation(vt[0, bi], turned(ut[0, bi], deg, rng)).T,
                           ut[near, bi]).mean() for _ in range(5)]  # fmt: skip
                row.append(float(np.mean(e)))
            bones[k].append(row)
    o = np.mean(offs, 0)
    print(f"1. MPJPE {o[0]:.1f} mm; without each frame's mean offset {o[1]:.1f}; the offset's "
          f"mean |x|, |y|, |z| (camera axes) {o[2]:.0f}, {o[3]:.0f}, {o[4]:.0f} mm")  # fmt: skip
    P = np.concatenate(rows_plane)
    P = P[np.isfinite(P).all(1) & (P[:, 3] > 15)]
    print(
        f"2. elbow flexion error by the bending plane's angle to the image plane ({len(P)} arm-frames):"
    )
    for lo in range(0, 90, 15):
        s = (P[:, 0] >= lo) & (P[:, 0] < lo + 15)
        print(f"   {lo:2d}-{lo + 15:2d} deg: n {s.sum():5d}  run {P[s, 1].mean():5.1f}  "
              f"MediaPipe {P[s, 2].mean():5.1f}  true flexion {P[s, 3].mean():5.1f}")  # fmt: skip
    X = np.concatenate(flex)
    X = X[np.isfinite(X).all(1)]
    print(f"3. elbow flexion per true degree: MediaPipe {np.polyfit(X[:, 0], X[:, 1], 1)[0]:.2f} "
          f"(correlation {np.corrcoef(X[:, 0], X[:, 1])[0, 1]:.2f}), the run "
          f"{np.polyfit(X[:, 0], X[:, 2], 1)[0]:.2f}")  # fmt: skip
    for lo in range(0, 160, 20):
        s = (X[:, 0] >= lo) & (X[:, 0] < lo + 20)
        if s.sum():
            print(f"   true {lo:3d}-{lo + 20:3d}: MediaPipe signed {np.mean(X[s, 1] - X[s, 0]):6.1f}, "
                  f"the run {np.mean(X[s, 2] - X[s, 0]):6.1f}")  # fmt: skip
    for seg, label in (("shoulder", "upper arm"), ("elbow", "forearm")):
        S = np.concatenate([x for j, x in signs if j == seg])
        S = S[np.isfinite(S).all(1)]
        big = np.abs(S[:, 0]) > 0.3
        fw, mw = np.sign(S[:, 1]) != np.sign(S[:, 0]), np.sign(S[:, 2]) != np.sign(S[:, 0])
        share = S[big & fw, 3].sum() / S[:, 3].sum()
        print(f"4. {label}, out of the image plane by > 17 deg in {big.mean():.0%}: depth sign wrong, "
              f"the run {fw[big].mean():.1%}, MediaPipe {mw[big].mean():.1%}, both "
              f"{(fw & mw)[big].mean():.1%}; the run's wrong-sign frames carry {share:.0%} of "
              f"the elbow error, at {S[big & fw, 3].mean():.1f} deg against "
              f"{S[big & ~fw, 3].mean():.1f} with the sign right")  # fmt: skip
    print(
        "5. MediaPipe's bone-direction error in its trunk axes (deg; as detected / frame 0's "
        "correction / the session's best constant / frame 0 turned by 5, 10, 15, 20 deg):"
    )
    for k, bname in enumerate(ARM_BONES):
        r = np.mean(bones[k], 0)
        print(f"   {bname:8s} " + " / ".join(f"{x:.1f}" for x in r))
    O = np.concatenate(own)
    O = O[np.isfinite(O).all(1)]
    lose, both = (O[:, 0] > 30) & (O[:, 1] < 15), (O[:, 0] > 30) & (O[:, 1] > 30)
    win = (O[:, 0] < 15) & (O[:, 1] > 30)
    print(f"6. arm-bone directions ({len(O)} bone-frames): the run {O[:, 0].mean():.1f} deg, "
          f"MediaPipe {O[:, 1].mean():.1f}; the run beyond 30 deg where MediaPipe is within 15 "
          f"in {lose.mean():.1%} of them, carrying {O[lose, 0].sum() / O[:, 0].sum():.1%} of the "
          f"run's error; both beyond 30 in {both.mean():.1%} ({O[both, 0].sum() / O[:, 0].sum():.1%}); "
          f"the run within 15 where MediaPipe is beyond 30 in {win.mean():.1%}")  # fmt: skip


if __name__ == "__main__":
    main()
