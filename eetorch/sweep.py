"""Batches of runs: data-set sweeps, resume, thread budgets and atomic outputs.

Nothing here schedules runs: Hydra's sweeper and launchers do (``conf/hydra/launcher``).
This module gives them what they need:

- :func:`find_sequences` lists the sequence directories under a data-set root, and the
  ``eetorch.dataset`` resolver turns ``dataset.root`` into the sweeper's ``sequence.path``
  list (``hydra.sweeper.params`` in ``conf/run.yaml``), so
  ``python -m eetorch.run -m dataset.root=DIR space=ee,fp`` runs every sequence under ``DIR``.
- :func:`config_hash` identifies a run's configuration; :func:`completed_run` tells whether
  a run directory already holds complete results for it (the resume check).
- :func:`atomic_path` writes a file under a temporary name and renames it, so a killed run
  leaves either no file or a complete one.
- :func:`default_threads` gives each run its share of the machine's cores from the launcher
  configuration, so parallel workers do not oversubscribe them.

Only the standard library and OmegaConf are imported: the checks run before torch loads.
"""

from __future__ import annotations

import fnmatch
import hashlib
import json
import os
import tempfile
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from eetorch.errors import ConfigError, WriteError, disk_full

HASH_EXCLUDE: tuple[str, ...] = ("threads", "outputs.progress", "resume", "dataset", "verbose")
"""Configuration keys that do not enter :func:`config_hash`: they change neither the
results nor the files written (thread count, progress bar, the resume switch, the
data-set root that only generates ``sequence.path``, and how errors are reported)."""

SEQUENCE_FILE = "sequence.json"

_TAG_SKIP = frozenset(
    {"name", "path", "seed", "render_seconds", "num_frames", "generator", "motion_params", "format"}
)


# ----------------------------------------------------------------------------- hashing


def _drop(cfg: Mapping[str, Any], dotted: str) -> dict[str, Any]:
    head, _, rest = dotted.partition(".")
    out = dict(cfg)
    if head not in out:
        return out
    if rest:
        if isinstance(out[head], Mapping):
            out[head] = _drop(out[head], rest)
    else:
        del out[head]
    return out


def hashed_config(cfg: Mapping[str, Any], exclude: Sequence[str] = HASH_EXCLUDE) -> dict:
    """The part of a resolved run configuration that :func:`config_hash` covers.

    Args:
        cfg: the resolved configuration as plain dicts (no ``hydra`` node: Hydra removes it
            from the job's config; a ``hydra`` key, if present, is dropped too).
        exclude: dotted keys to leave out.

    Returns:
        A copy of ``cfg`` without ``hydra`` and the ``exclude`` keys.
    """
    out = _drop(cfg, "hydra")
    for key in exclude:
        out = _drop(out, key)
    return out


def config_hash(cfg: Mapping[str, Any], exclude: Sequence[str] = HASH_EXCLUDE) -> str:
    """A 16-hex-digit SHA-256 of the canonical JSON of :func:`hashed_config`.

    Keys are sorted, so the order of the YAML files does not matter; values are compared
    as JSON (``1`` and ``1.0`` differ, as they do in the configuration).
    """
    text = json.dumps(hashed_config(cfg, exclude), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]


# ----------------------------------------------------------------------------- resume


def required_outputs(outputs: Mapping[str, Any] | None) -> list[str]:
    """The files a complete run directory holds, given the ``outputs`` config node."""
    outputs = outputs or {}
    files = ["poses.npz", "angles.npz", "metrics.json"]
    if outputs.get("plots", True):
        files.append("trajectories.png")
    if outputs.get("video", True):
        files.append("overlay.mp4")
    return files


def completed_run(
    outdir: str | os.PathLike, chash: str, outputs: Mapping[str, Any] | None = None
) -> dict[str, Any] | None:
    """The metrics of a complete earlier run of the same configuration in ``outdir``.

    Complete means: ``metrics.json`` parses, carries ``config_hash == chash`` and no
    ``error``, and every file of :func:`required_outputs` exists. Every result file is
    written atomically (:func:`atomic_path`), so existing files are whole.

    Returns:
        The saved metrics, or ``None`` when the run has to be (re)done.
    """
    out = Path(outdir)
    try:
        metrics = json.loads((out / "metrics.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(metrics, dict) or metrics.get("config_hash") != chash:
        return None
    if metrics.get("error"):
        return None
    if not all((out / f).is_file() for f in required_outputs(outputs)):
        return None
    return metrics


def completed_job(cfg: Mapping[str, Any], outdir: str | os.PathLike) -> dict[str, Any] | None:
    """:func:`completed_run` for a run configuration, or ``None`` when ``resume`` is false."""
    if not cfg.get("resume", True):
        return None
    return completed_run(outdir, config_hash(cfg), cfg.get("outputs"))


def remove_temporaries(outdir: str | os.PathLike) -> list[Path]:
    """Delete the temporary files a killed run left in ``outdir`` (``.<name>.*.tmp*``)."""
    removed = []
    for p in Path(outdir).glob(".*.tmp*"):
        if p.is_file():
            p.unlink(missing_ok=True)
            removed.append(p)
    return removed


@contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """A temporary path next to ``path`` that replaces it when the block succeeds.

    The temporary name keeps the extension (``.overlay.XXXX.tmp.mp4``), so writers that
    choose a format by extension (OpenCV, matplotlib, ``np.savez``) work unchanged. On an
    exception the temporary file is deleted and ``path`` is left as it was; a process
    killed inside the block leaves only the temporary file (see :func:`remove_temporaries`).

    Example:
        >>> with atomic_path(outdir / "error.png") as tmp:  # doctest: +SKIP
        ...     fig.savefig(tmp)
    """
    path = Path(path)
    fd, tmp = tempfile.mkstemp(
        dir=path.parent, prefix=f".{path.stem}.", suffix=f".tmp{path.suffix}"
    )
    os.close(fd)
    try:
        try:
            yield Path(tmp)
        except OSError as err:  # a full disk names the file the user asked for, not the temporary
            if disk_full(err) or isinstance(err, WriteError):
                raise WriteError(path, err) from err
            raise
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp creates 0600
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


# ----------------------------------------------------------------------------- data sets


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None


def _scalar_tags(d: Any) -> dict[str, Any]:
    """Scalar fields of a JSON object, plus its ``tags`` (a dict, or a list of names)."""
    if not isinstance(d, dict):
        return {}
    out: dict[str, Any] = {}
    for k, v in d.items():
        if k in _TAG_SKIP or k == "tags":
            continue
        if isinstance(v, (str, int, float, bool)):
            out[k] = v
        elif k == "image_size" and isinstance(v, list) and len(v) == 2:
            out[k] = f"{v[0]}x{v[1]}"
    tags = d.get("tags")
    if isinstance(tags, dict):
        out.update({str(k): v for k, v in tags.items() if isinstance(v, (str, int, float, bool))})
    elif isinstance(tags, list):
        out.update({str(t): True for t in tags})
    return out


def sequence_tags(seq_dir: str | os.PathLike) -> dict[str, Any]:
    """Descriptive tags of a sequence directory, for filtering and grouping runs.

    Merged, later sources winning: the directory's entry in ``../../suite.json`` or
    ``../suite.json`` (matched by its ``path`` relative to the suite, e.g. ``"dev/walk"``, or
    else by ``name``), ``synth.json``, and the ``tags`` of ``sequence.json``. From the first two,
    scalar fields are tags (e.g. ``split``, ``variant``, ``motion``, ``noise_sigma``; not
    ``name``, ``seed``, ``num_frames``, ``render_seconds``); a ``tags`` object or list is
    merged in. ``image_size`` becomes ``"WxH"``.
    """
    d = Path(seq_dir)
    tags: dict[str, Any] = {}
    for up in (d.parent.parent, d.parent):  # the nearer suite.json wins
        suite = _read_json(up / "suite.json")
        entries = suite.get("sequences") if isinstance(suite, dict) else suite
        if not isinstance(entries, list):
            continue
        rel = d.relative_to(up).as_posix()
        for e in entries:
            if not isinstance(e, dict):
                continue
            if e.get("path") == rel or ("path" not in e and e.get("name") == rel):
                tags.update(_scalar_tags(e))
    tags.update(_scalar_tags(_read_json(d / "synth.json")))
    seq = _read_json(d / SEQUENCE_FILE)
    if isinstance(seq, dict):
        tags.update(_scalar_tags({"tags": seq.get("tags")}))
    return tags


def find_sequences(
    root: str | os.PathLike,
    include: str | Sequence[str] = "*",
    exclude: str | Sequence[str] = (),
    where: Mapping[str, Any] | None = None,
) -> list[Path]:
    """Every sequence directory (one holding ``sequence.json``) under ``root``.

    Args:
        root: the data-set directory (itself a sequence directory, or any tree of them;
            hidden directories are skipped and a sequence directory is not searched further).
        include: glob patterns on the directory's path relative to ``root`` (``/``-separated,
            e.g. ``"*_320x240"`` or ``"subject1/*"``); a sequence matching none is left out.
            The result is ordered by the first matching pattern, then by path, so the
            patterns also set the order of the sweep.
        exclude: glob patterns of directories to leave out.
        where: tag filter: keep a sequence only if every ``key: value`` equals its
            :func:`sequence_tags` (compared as strings; a list value means any of them).

    Returns:
        Absolute paths.

    Raises:
        FileNotFoundError: ``root`` is not a directory, or no sequence matches.
    """
    base = Path(root).expanduser().resolve()
    if not base.is_dir():
        raise FileNotFoundError(f"dataset.root {base} is not a directory")
    include = [include] if isinstance(include, str) else list(include or ["*"])
    exclude = [exclude] if isinstance(exclude, str) else list(exclude or [])
    found: list[Path] = []
    if (base / SEQUENCE_FILE).is_file():
        found.append(base)
    else:
        for cur, dirs, files in os.walk(base):
            dirs[:] = sorted(x for x in dirs if not x.startswith("."))
            if cur != str(base) and SEQUENCE_FILE in files:
                found.append(Path(cur))
                dirs[:] = []
    ranked = []
    for p in found:
        rel = p.relative_to(base).as_posix() if p != base else p.name
        rank = next((i for i, pat in enumerate(include) if fnmatch.fnmatchcase(rel, pat)), None)
        if rank is None or any(fnmatch.fnmatchcase(rel, pat) for pat in exclude):
            continue
        if where:
            tags = sequence_tags(p)
            ok = True
            for k, v in where.items():
                wanted = [str(x) for x in v] if isinstance(v, (list, tuple)) else [str(v)]
                if k not in tags or str(tags[k]) not in wanted:
                    ok = False
                    break
            if not ok:
                continue
        ranked.append((rank, rel, p))
    if not ranked:
        raise FileNotFoundError(
            f"no sequence directory (with {SEQUENCE_FILE}) under {base} matches "
            f"include={include} exclude={exclude} where={dict(where or {})}"
        )
    return [p for _, _, p in sorted(ranked)]


def _quote(value: Any) -> str:
    """``value`` as a Hydra override value (a single-quoted string, or ``null``)."""
    if value is None:
        return "null"
    s = str(value).replace("\\", "\\\\").replace("'", "\\'")
    return f"'{s}'"


def sweep_sequence_paths(dataset: Any, current: Any) -> str:
    """The ``sequence.path`` value of ``hydra.sweeper.params`` (the ``eetorch.dataset`` resolver).

    Args:
        dataset: the ``dataset`` config node (``root``, ``include``, ``exclude``, ``where``),
            or a bare root path.
        current: the composed ``sequence.path`` (used when no root is set).

    Returns:
        A comma-separated list of quoted paths (a sweep), or the current value alone.
    """
    if dataset is None or isinstance(dataset, (str, os.PathLike)):
        dataset = {"root": dataset}
    root = dataset.get("root")
    if not root:
        return _quote(current)
    paths = find_sequences(
        root,
        include=dataset.get("include") or "*",
        exclude=dataset.get("exclude") or (),
        where=dataset.get("where") or None,
    )
    return ",".join(_quote(p) for p in paths)


def register_resolvers() -> None:
    """Register ``${eetorch.dataset:}`` (see :func:`sweep_sequence_paths`) with OmegaConf."""
    from omegaconf import OmegaConf

    def _resolve(*, _root_):
        ds = OmegaConf.select(_root_, "dataset", default=None)
        if ds is not None and not isinstance(ds, (str, int, float)):
            ds = OmegaConf.to_container(ds, resolve=True)
        cur = OmegaConf.select(_root_, "sequence.path", default=None)
        return sweep_sequence_paths(ds, cur)

    OmegaConf.register_new_resolver("eetorch.dataset", _resolve, replace=True)


# ----------------------------------------------------------------------------- threads


def available_cores() -> int:
    """CPU cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def _int(v: Any) -> int | None:
    try:
        return int(v)
    except (TypeError, ValueError):  # None, or an interpolation left unresolved
        return None


def launcher_config(node: Any) -> dict[str, Any]:
    """A Hydra launcher config node as a plain dict, interpolations resolved where they can be."""
    from omegaconf import OmegaConf

    try:
        return dict(OmegaConf.to_container(node, resolve=True))
    except Exception:  # an interpolation that only resolves on the launching side
        return dict(OmegaConf.to_container(node, resolve=False))


def default_threads(launcher: Mapping[str, Any] | None, cores: int | None = None) -> int | None:
    """Torch threads for one run, from the launcher that runs it.

    - ``SLURM_CPUS_PER_TASK`` in the environment: that many (what Slurm allocated).
    - joblib (``n_jobs``): ``cores // n_jobs`` (``n_jobs < 0`` means ``cores + 1 + n_jobs``
      workers, joblib's convention), at least 1.
    - submitit (``cpus_per_task``): ``cpus_per_task``, or 1 when unset (every local job runs
      at once; Slurm allocates one CPU by default).
    - Ray (``ray.remote.num_cpus``): that, or 1.
    - anything else (Hydra's basic launcher runs jobs one after another): ``None``, torch's
      default.

    A set ``OMP_NUM_THREADS`` caps the result (joblib's workers set it, and so may the user).
    """
    cores = cores or available_cores()
    n: int | None = None
    env = os.environ.get("SLURM_CPUS_PER_TASK")
    launcher = dict(launcher or {})
    target = str(launcher.get("_target_", ""))
    if env and env.isdigit():
        n = int(env)
    elif "n_jobs" in launcher:
        jobs = _int(launcher.get("n_jobs"))
        if not jobs:  # unknown: assume the machine is full
            n = 1
        else:
            workers = cores + 1 + jobs if jobs < 0 else jobs
            n = max(1, cores // max(1, workers))
    elif "submitit" in target or "cpus_per_task" in launcher:
        n = _int(launcher.get("cpus_per_task")) or 1
    elif "ray" in target.lower():
        remote = (launcher.get("ray") or {}).get("remote") or {}
        n = _int(remote.get("num_cpus")) or 1
    if n is None:
        return None
    cap = os.environ.get("OMP_NUM_THREADS", "")
    if cap.isdigit() and int(cap) > 0:
        n = min(n, int(cap))
    return max(1, n)


def prepare_job(
    cfg: dict[str, Any], launcher: Mapping[str, Any] | None, multirun: bool
) -> dict[str, Any]:
    """The job's configuration as :func:`eetorch.session.pipeline.run_tracking` takes it.

    Sets ``threads`` (when null) from :func:`default_threads`, and checks the data-set keys:
    ``dataset.root`` needs a multirun (``-m``), and then ``sequence.path`` is one of its
    sequences.

    Raises:
        ConfigError: ``dataset.root`` set in a single run, or ``sequence.path`` outside it.
    """
    cfg = dict(cfg)
    ds = cfg.get("dataset")
    root = ds.get("root") if isinstance(ds, Mapping) else ds
    if root:
        if not multirun:
            raise ConfigError(
                f"dataset.root={root} sweeps over its sequences: run with -m "
                "(python -m eetorch.run -m dataset.root=DIR ...)"
            )
        path = (cfg.get("sequence") or {}).get("path")
        base = Path(str(root)).expanduser().resolve()
        if not path or not Path(str(path)).expanduser().resolve().is_relative_to(base):
            raise ConfigError(
                f"sequence.path={path} is not under dataset.root={base}: set one or the other"
            )
    if cfg.get("threads") is None:
        cfg["threads"] = default_threads(launcher)
    return cfg


__all__ = [
    "HASH_EXCLUDE",
    "atomic_path",
    "available_cores",
    "completed_job",
    "completed_run",
    "config_hash",
    "default_threads",
    "find_sequences",
    "hashed_config",
    "launcher_config",
    "prepare_job",
    "register_resolvers",
    "remove_temporaries",
    "required_outputs",
    "sequence_tags",
    "sweep_sequence_paths",
]
