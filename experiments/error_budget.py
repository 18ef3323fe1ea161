"""Where the tracking error comes from: an error budget per sequence and per frame.

For every sequence (shared format, with ground truth) this measures, with the tracker's own
configuration (``conf/``, overridable with Hydra-style ``key=value`` arguments):

* ``model``: the body model's floor: the ground truth fitted by IK on all ten joints
  (:func:`eetorch.data.retarget.retarget_joints`) against the ground truth. No tracker can do
  better with this skeleton.
* ``ik_only``: the end-effectors given exactly (the ground truth's head and wrists), the rest
  of the pose by the tracker's IK warm-started from the previous frame: the posture ambiguity of
  end-effector space (elbows, shoulders, torso) without any image.
With ``keypoints=mediapipe`` (or ``+preset=accurate``) the filters use the keypoint term too; the
``likelihood`` probe is the image term alone.

* ``likelihood``: (a) the likelihood's bias. Around the ground-truth pose, ``M`` poses are drawn
  (end-effectors ``N(truth, sigma_a^2)``, IK from the true pose) and the energy picks the best;
  its error is what a perfect search would converge to. Also reported: the energy at the truth
  and the fraction of candidates more than 50 mm away whose energy is below the truth's
  (false optima).
* ``proposal``: (b) the filter with every particle's end-effectors drawn around the truth each
  frame (the tracker's own noise), weighted by the image: search removed, the rest is IK
  posture ambiguity and weighting.
* ``root_given``: (d) the filter with the true root (pelvis position and orientation) given.
* ``filter``: the tracker as configured, with (c) the weights: mean ESS and how often the
  particle nearest the truth carries the largest weight (and its mean weight rank).

Each error is split per joint and into depth (along the camera's optical axis) and image-plane
parts. Usage::

    python experiments/error_budget.py data/mocap/dev/* --frames 60 --out outputs/error_budget \
        space=ee particles=25

Writes ``budget.json`` (everything, per frame) and ``budget.md`` (the table) into ``--out``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import numpy as np  # noqa: E402
import torch  # noqa: E402
from hydra import compose, initialize_config_dir  # noqa: E402
from omegaconf import OmegaConf  # noqa: E402

from eetorch.background import resolve_background  # noqa: E402
from eetorch.body.skeleton import STANDARD_JOINTS  # noqa: E402
from eetorch.data import load_sequence  # noqa: E402
from eetorch.data.retarget import retarget_joints  # noqa: E402
from eetorch.features import compute_features  # noqa: E402
from eetorch.filter.smc import ParticleFilter  # noqa: E402
from eetorch.ik import IKConfig  # noqa: E402
from eetorch.inference.smc import (  # noqa: E402
    PoseModel,
    image_to_tensor,
    limb_segments,
    particle_spread,
    train_first_frame,
)
from eetorch.likelihood import LikelihoodConfig, energy  # noqa: E402
from eetorch.session.build import build_keypoints, build_space, build_subject  # noqa: E402
from eetorch.spaces.end_effector import EndEffectorSpace  # noqa: E402

CONF = Path(__file__).resolve().parents[1] / "conf"


def split_error(est: np.ndarray, gt: np.ndarray, R: np.ndarray) -> dict[str, np.ndarray]:
    """Per-frame, per-joint error ``(T, J)`` (mm): total, depth and image-plane parts."""
    d = (est - gt) @ R.T  # camera axes
    return {
        "total": 1000 * np.linalg.norm(d, axis=-1),
        "depth": 1000 * np.abs(d[..., 2]),
        "plane": 1000 * np.linalg.norm(d[..., :2], axis=-1),
    }


def summary(est: np.ndarray, gt: np.ndarray, R: np.ndarray, frames=slice(1, None)) -> dict:
    e = split_error(est[frames], gt[frames], R)
    per_frame = np.nanmean(e["total"], axis=1)
    return {
        "mpjpe_mm": float(np.nanmean(e["total"])),
        "depth_mm": float(np.nanmean(e["depth"])),
        "plane_mm": float(np.nanmean(e["plane"])),
        "lost_frames": int(np.sum(per_frame > 150)),
        "per_joint_mm": {
            n: float(np.nanmean(e["total"][:, j])) for j, n in enumerate(STANDARD_JOINTS)
        },
        "per_frame_mm": [float(x) for x in per_frame],
    }


class Recording(PoseModel):
    """The tracker's model that keeps, per frame, the weighted particles' poses and log-likelihoods."""

    def __post_init__(self) -> None:
        super().__post_init__()
        self.records: dict[int, tuple[torch.Tensor, torch.Tensor]] = {}
        self.override = None  # fn(state, t) -> state, applied after the space's propagation

    def propagate(self, state, t, generator, part=None):
        state = super().propagate(state, t, generator, part)
        return state if self.override is None else self.override(state, t)

    def log_likelihood(self, state, observation, t, part=None):
        ll = super().log_likelihood(state, observation, t, part)
        self.records[t] = (state["theta"].detach().clone(), ll.detach().clone())
        return ll


def run_filter(model: Recording, feats, P, filt, seed):
    pf = ParticleFilter(
        model,
        P,
        resampler=filt.get("resampler", "multinomial"),
        ess_threshold=float(filt.get("ess_threshold", 1.0)),
        estimator=filt.get("estimator", "mean"),
        generator=torch.Generator().manual_seed(seed),
        t0=1,
        partitioned=bool(filt.get("partitioned", False)),
        layers=int(filt.get("layers", 0)),
        beta=float(filt.get("beta", 0.5)),
        shrink=float(filt.get("shrink", 0.5)),
    )
    thetas, ess = [model.theta0[0]], [float(P)]
    kp = model.keypoints
    for f in feats[1:]:
        t = pf.t
        r = pf.step(f)
        est = r.estimate.detach()
        if kp is not None and kp.refine > 0:  # the reported pose, as the tracker reports it
            est = model.refine(est, t, particle_spread(pf, kp.refine_spread_min), kp.refine)
        thetas.append(est[0])
        ess.append(r.ess)
    return torch.stack(thetas), np.array(ess)


def budget_sequence(path: Path, cfg: dict, frames: int, seed: int, M: int, sigma_a: float) -> dict:
    seq = load_sequence(path)
    T = min(seq.num_frames, frames)
    gt = seq.gt_joints[:T]
    R = seq.camera.R.detach().cpu().double().numpy()
    dt = torch.float64
    body, theta0, _ = build_subject(
        {**cfg, "dtype": "float64", "device": "cpu"}, seq.initial_joints
    )
    std = body.standard_index

    def joints(theta):
        with torch.no_grad():
            return body.points(theta)[:, std].numpy()

    rt = retarget_joints(gt, seq.fps)
    gt_theta = rt.theta.to(dt)
    out: dict = {"sequence": seq.name, "frames": T, "model": summary(joints(gt_theta), gt, R)}

    ik = IKConfig(**dict(cfg["ik"]))
    space = build_space(dict(cfg["space"]), body, ik)
    lcfg = LikelihoodConfig(**dict(cfg["likelihood"]))
    camera = seq.camera.to(dtype=dt)
    bg, bg_src = resolve_background(
        seq.background, seq.frames, cfg["sequence"].get("background", "auto")
    )
    out["background"] = bg_src
    bgt = None if bg is None else image_to_tensor(bg, dt, "cpu")
    imgs = [image_to_tensor(seq.frames[t], dt, "cpu") for t in range(T)]
    feats = [
        compute_features(im, bgt, lcfg.bg_threshold, lcfg.bg_scale, lcfg.gradient) for im in imgs
    ]
    appearance = train_first_frame(body, camera, theta0, imgs[0], bgt, lcfg)
    kp = build_keypoints(dict(cfg.get("keypoints") or {}), seq, T)
    out["keypoints"] = "none" if kp is None else "mediapipe"
    P = int(cfg["particles"])
    filt = dict(cfg["filter"])

    # ik_only: exact end-effectors, IK warm-started from the previous frame's solution
    if isinstance(space, EndEffectorSpace):
        th = [theta0[0]]
        gt_state = space.state_of(gt_theta)
        for t in range(1, T):
            start = th[-1][None].clone()
            if space._root is not None:  # the filtered root is part of the state: the truth's
                start[:, space._root] = gt_theta[t, space._root]
            th.append(space.solve_ik(gt_state[t : t + 1], start).theta[0])
        out["ik_only"] = summary(joints(torch.stack(th)), gt, R)

    # (a) the likelihood's optimum near the truth
    probe = list(range(max(1, T // 10), T, max(1, T // 10)))
    gen = torch.Generator().manual_seed(seed)
    eeb = EndEffectorSpace(
        body,
        ik=IKConfig(method="lm", max_iter=20, tol=1e-4),
        root="state",
        root_dofs=("root_tx", "root_ty", "root_tz", "root_yaw", "root_pitch", "root_roll"),
        stiffness={"root": 1.0, "spine": 10.0},
    )
    best_err, gt_energy, false_opt, best_energy = [], [], [], []
    best_j = np.full_like(gt, np.nan)
    for t in probe:
        g = gt_theta[t : t + 1].expand(M, -1).clone()
        s = eeb.state_of(g)
        s = s + sigma_a * torch.randn(s.shape, generator=gen, dtype=dt)
        cand = torch.cat([gt_theta[t : t + 1], eeb.solve_ik(s, g).theta])
        with torch.no_grad():
            e = energy(feats[t], limb_segments(body, camera, cand), body.limb_widths(), appearance)
        cj = joints(cand)
        err = 1000 * np.linalg.norm(cj - gt[t], axis=-1).mean(-1)
        k = int(torch.argmin(e))
        best_j[t] = cj[k]
        best_err.append(err[k])
        gt_energy.append(float(e[0]))
        best_energy.append(float(e[k]))
        false_opt.append(float(np.mean((e[1:].numpy() < float(e[0])) & (err[1:] > 50))))
    sel = np.array(probe)
    la = summary(best_j[sel], gt[sel], R, frames=slice(None))
    la.update(
        probed_frames=probe,
        energy_truth=gt_energy,
        energy_best=best_energy,
        false_optima_fraction=float(np.mean(false_opt)),
    )
    out["likelihood"] = la

    def tracked(model, name):
        theta, ess = run_filter(model, feats, P, filt, seed)
        res = summary(joints(theta), gt, R)
        res["mean_ess"] = float(np.mean(ess[1:]))
        out[name] = res
        return model

    # the tracker as configured, with its weights
    t0 = time.perf_counter()
    m = tracked(Recording(space, body, camera, appearance, theta0, kp), "filter")
    out["filter"]["seconds"] = time.perf_counter() - t0
    top, ranks = [], []
    for t, (th, ll) in sorted(m.records.items()):
        d = np.linalg.norm(joints(th) - gt[t], axis=-1).mean(-1)
        near = int(np.argmin(d))
        order = torch.argsort(ll, descending=True).tolist()
        top.append(order[0] == near)
        ranks.append(order.index(near) + 1)
    out["filter"]["nearest_is_heaviest"] = float(np.mean(top))
    out["filter"]["nearest_weight_rank"] = float(np.mean(ranks))

    # (b) the proposal around the true end-effectors
    if isinstance(space, EndEffectorSpace):
        gs = space.state_of(gt_theta)

        def around_truth(state, t):
            n = state["s"].shape[0]
            s = gs[t : t + 1] + space._sigma * torch.randn((n, space.dim), generator=gen, dtype=dt)
            th = state["theta"]
            if space._root is not None:  # the filtered root around the truth's as well
                th = th.clone()
                r = gt_theta[t, space._root]
                th[:, space._root] = r + space._root_sigma * torch.randn(
                    (n, r.shape[0]), generator=gen, dtype=dt
                )
            res = space.solve_ik(s, th)
            return {**state, "s": space.state_of(res.theta), "theta": res.theta}

        m = Recording(space, body, camera, appearance, theta0, kp)
        m.override = around_truth
        tracked(m, "proposal")

    # (d) the true root given
    root_dofs = ("root_tx", "root_ty", "root_tz", "root_yaw", "root_pitch", "root_roll")
    ridx = body.dof_index(list(root_dofs))
    if isinstance(space, EndEffectorSpace):
        kw = dict(cfg["space"])
        kw.update(root="state", root_dofs=list(root_dofs), root_sigma=[0.0, 0.0], root_damping=0.0)
        rspace = build_space(kw, body, ik)

        def true_root(state, t):
            th = state["theta"].clone()
            th[:, ridx] = gt_theta[t, ridx]
            res = rspace.solve_ik(state["s"], th)
            return {
                **state,
                "theta": res.theta,
                "s": rspace.state_of(res.theta),
                "root_prev": res.theta[:, ridx],
            }
    else:
        rspace = space

        def true_root(state, t):
            th = state["theta"].clone()
            th[:, ridx] = gt_theta[t, ridx]
            return {**state, "theta": th}

    m = Recording(rspace, body, camera, appearance, theta0, kp)
    m.override = true_root
    tracked(m, "root_given")
    return out


ROWS = ("model", "ik_only", "likelihood", "proposal", "root_given", "filter")


def table(results: list[dict]) -> str:
    head = "| sequence | " + " | ".join(ROWS) + " | ESS | nearest heaviest |"
    lines = [head, "|" + "---|" * (len(ROWS) + 3)]

    def cell(r, k):
        if k not in r:
            return "-"
        x = r[k]
        return f"{x['mpjpe_mm']:.0f} ({x['depth_mm']:.0f}/{x['plane_mm']:.0f})"

    for r in results:
        f = r["filter"]
        lines.append(
            f"| {r['sequence']} | "
            + " | ".join(cell(r, k) for k in ROWS)
            + f" | {f['mean_ess']:.1f} | {100 * f['nearest_is_heaviest']:.0f} % |"
        )
    means = {k: np.mean([r[k]["mpjpe_mm"] for r in results if k in r]) for k in ROWS}
    lines.append("| **mean** | " + " | ".join(f"**{means[k]:.0f}**" for k in ROWS) + " | | |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("sequences", nargs="+", type=Path)
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--candidates", type=int, default=300, help="M of the likelihood probe")
    ap.add_argument("--sigma", type=float, default=0.05, help="sigma_a of the probe (m)")
    ap.add_argument("--out", type=Path, default=Path("outputs/error_budget"))
    args, overrides = ap.parse_known_args(argv)
    with initialize_config_dir(str(CONF), version_base="1.3"):
        cfg = OmegaConf.to_container(compose("run", overrides=overrides), resolve=False)
    cfg["sequence"].pop("name", None)
    torch.set_num_threads(int(cfg.get("threads") or torch.get_num_threads()))
    results = []
    for p in args.sequences:
        if not (p / "sequence.json").exists():
            continue
        t0 = time.perf_counter()
        r = budget_sequence(p, cfg, args.frames, args.seed, args.candidates, args.sigma)
        results.append(r)
        print(
            f"{r['sequence']}: "
            + ", ".join(f"{k} {r[k]['mpjpe_mm']:.0f}" for k in ROWS if k in r)
            + f"  ({time.perf_counter() - t0:.0f} s)",
            flush=True,
        )
    args.out.mkdir(parents=True, exist_ok=True)
    meta = {"overrides": overrides, "frames": args.frames, "seed": args.seed}
    (args.out / "budget.json").write_text(json.dumps({"meta": meta, "results": results}, indent=1))
    md = table(results)
    (args.out / "budget.md").write_text(
        f"Overrides: `{' '.join(overrides) or '(defaults)'}`, {args.frames} frames, seed {args.seed}. "
        "Cells: MPJPE mm (depth / image-plane part).\n\n" + md + "\n"
    )
    print(md)
    return 0 if all(math.isfinite(r["filter"]["mpjpe_mm"]) for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
