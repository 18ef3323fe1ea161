"""Benchmark of the batched IK solvers (not a test).

For batches of warm-started end-effector problems (goals from FK of random in-limit
poses, warm starts one frame of motion away: every end-effector moved <= 5 cm), prints
the time per batch and the final error for eetorch's two methods, beside a per-problem
``scipy.optimize.least_squares`` loop (method 'trf' with bounds) and pytorch-kinematics'
``PseudoInverseIK`` (which handles a single serial chain only: it solves the left arm,
thorax -> left wrist, 13 DOF, position only, on the same poses), and writes JSON.

    python experiments/bench_ik.py [--sizes 25 100 1000 5000] [--repeats 5]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from pathlib import Path

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # before torch: see docs/benchmarks.md

import numpy as np  # noqa: E402
import torch  # noqa: E402


def make_problems(body, n, seed, max_move=0.05):
    """Goals from FK of random in-limit poses; warm starts one frame of motion away (every
    end-effector moved <= ``max_move``): ``(theta, goals, warm starts, end-effector index)``
    (tests/test_ik.py solves them too)."""
    g = torch.Generator().manual_seed(seed)
    lo, hi = body.lower.clone(), body.upper.clone()
    lo[:3], hi[:3] = -1.0, 1.0
    th = lo + torch.rand(n, body.dof, generator=g, dtype=body.dtype) * (hi - lo)
    idx = body.end_effector_index
    goals = body.points(th)[:, idx]
    delta = 0.05 * torch.randn(n, body.dof, generator=g, dtype=body.dtype)
    for _ in range(20):  # shrink until every end-effector moved <= max_move
        th0 = body.clamp(th + delta)
        move = (body.points(th0)[:, idx] - goals).norm(dim=-1).amax(-1)
        if bool((move <= max_move).all()):
            break
        delta = delta * torch.clamp(max_move / move.clamp_min(1e-12), max=1.0)[:, None] * 0.95
    return th, goals, body.clamp(th + delta), idx


def timed(fn, repeats):
    times, out = [], None
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times), out


def main() -> None:
    from scipy.optimize import least_squares

    from eetorch.body import BodyModel
    from eetorch.ik import IKConfig, solve

    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", type=int, nargs="+", default=[25, 100, 1000, 5000])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--scipy-max", type=int, default=25, help="largest batch for the scipy loop")
    ap.add_argument("--out", default="outputs/bench_ik.json")
    ap.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's)")
    args = ap.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)

    body = BodyModel(dtype=torch.float32)
    rows = []
    for n in args.sizes:
        th, goals, th0, idx = make_problems(body, n, seed=n)
        for method, iters in (("lm", 10), ("gp", 100)):
            cfg = IKConfig(method=method, max_iter=iters, tol=1e-4)
            t, res = timed(
                lambda cfg=cfg: solve(
                    lambda x: body.points_and_jacobian(x, idx),
                    lambda x: body.points(x)[:, idx],
                    goals,
                    th0,
                    body.lower,
                    body.upper,
                    cfg,
                ),
                args.repeats,
            )
            rows.append(_row(f"eetorch {method}", n, t, res.error.double().numpy()))
        if n <= args.scipy_max:
            b64 = BodyModel(dtype=torch.float64)
            g64, t64 = goals.double(), b64.clamp(th0.double())
            lo, hi = b64.lower.numpy(), b64.upper.numpy()

            def scipy_loop(b64=b64, g64=g64, t64=t64, lo=lo, hi=hi):
                errs = []
                for p in range(g64.shape[0]):
                    g = g64[p].numpy().ravel()

                    def fun(x, g=g):
                        return b64.points(torch.from_numpy(x)[None])[0, idx].numpy().ravel() - g

                    def jac(x):
                        J = b64.points_and_jacobian(torch.from_numpy(x)[None], idx)[1][0]
                        return J.reshape(9, -1).numpy()

                    r = least_squares(fun, t64[p].numpy(), jac=jac, bounds=(lo, hi), method="trf")
                    errs.append(np.linalg.norm(fun(r.x).reshape(3, 3), axis=1).max())
                return np.array(errs)

            t, errs = timed(scipy_loop, 1)
            rows.append(_row("scipy trf loop", n, t, errs))
        rows.append(_pk_row(body, th, th0, n, args.repeats))
    _print(rows)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    meta = {
        "machine": platform.platform(),
        "processor": platform.processor(),
        "torch_threads": torch.get_num_threads(),
        "torch": torch.__version__,
    }
    Path(args.out).write_text(json.dumps({"meta": meta, "rows": rows}, indent=2))
    print(f"wrote {args.out}")


def _pk_row(body, th, th0, n, repeats):
    """pytorch-kinematics PseudoInverseIK on the left-arm serial chain (its only case)."""
    import pytorch_kinematics as pk

    serial = pk.SerialChain(body.chain, "l_wrist", "thorax")
    names = serial.get_joint_parameter_names()
    cols = torch.tensor([body.dof_names.index(nm) for nm in names])
    lim = torch.stack([body.lower[cols], body.upper[cols]], dim=1)
    goal_tf = serial.forward_kinematics(th[:, cols])
    target = pk.Transform3d(matrix=goal_tf.get_matrix())
    ik = pk.PseudoInverseIK(
        serial,
        retry_configs=th0[:, cols][:1],
        joint_limits=lim,
        max_iterations=30,
        pos_tolerance=1e-4,
        rot_tolerance=1e9,
        orientation_weight=0.0,
        early_stopping_any_converged=True,
    )
    t, sol = timed(lambda: ik.solve(target), repeats)
    q = sol.solutions[:, 0]
    got = serial.forward_kinematics(q).get_matrix()[:, :3, 3]
    want = goal_tf.get_matrix()[:, :3, 3]
    err = (got - want).norm(dim=-1).double().numpy()
    return _row("pk PseudoInverseIK (left arm only)", n, t, err)


def _row(name, n, seconds, err):
    return {
        "solver": name,
        "batch": n,
        "ms_per_batch": seconds * 1e3,
        "median_error_mm": float(np.median(err) * 1e3),
        "frac_below_2mm": float(np.mean(err < 2e-3)),
        "max_error_mm": float(np.max(err) * 1e3),
    }


def _print(rows):
    hdr = f"{'solver':38s} {'batch':>6s} {'ms/batch':>10s} {'med err mm':>11s} {'<2mm':>6s}"
    print(hdr)
    print("-" * len(hdr))
    for r in rows:
        print(
            f"{r['solver']:38s} {r['batch']:6d} {r['ms_per_batch']:10.2f} "
            f"{r['median_error_mm']:11.3f} {r['frac_below_2mm']:6.3f}"
        )


if __name__ == "__main__":
    main()
