"""The captured-exercise suite: labelled segments of real motion capture as exercise sessions.

``python -m eetorch.synth --config-name synth_exercises clips=DIR out=DIR``
(:func:`write_exercise_suite`) renders every labelled segment of the clips in ``DIR`` as a
session of its catalogue exercise (:func:`eetorch.catalogue.catalogue_labels`), on the mocap
figure of the mocap benchmark (:mod:`eetorch.synth.mocap_figure`, built from the capture's
own skeleton, never the tracking model), seen from several cameras (:data:`VIEWS`: in front
and 30-45 degrees off, at a seated person's and a standing person's eye height), in clothing
and rooms drawn per session. Each session is a sequence directory of the shared format
(``OUT/<split>/<name>/``), optionally with a plain video of its frames (``video.mp4``, not
named by ``sequence.json``: the input of a tracker that knows nothing of the start), and its
truth (``truth.json``: the repetitions and each repetition's and side's range of motion and
peak in the exercise's unit, :mod:`eetorch.synth.exercise_truth`, counted from the captured
joints as rendered). ``OUT/suite.json`` lists every session with its truth, the clips of each
split and the labels skipped, so that a benchmark reads the suite without importing this
module.

Clips (:func:`find_clips`): CMU Acclaim ``<subject>_<trial>.amc`` beside ``<subject>.asf`` and
``<subject>_<trial>_truelabels.txt`` (mocap6 codes, one per 0.1 s); BVH clips ``<stem>.bvh``;
captures without a skeleton: C3D marker files ``<stem>.c3d`` (HDM05's marker set,
:func:`eetorch.data.c3d.read_c3d_joints`) and KERAAL Vicon target tables ``*-Vicon-*.txt``
(:func:`eetorch.data.keraal.read_keraal`), whose estimated joint centres the figure is built
from (:func:`eetorch.synth.mocap_figure.centre_skeleton`: each bone its median length, its
direction as captured; the legs, which they lack, standing under the pelvis for a C3D
capture and seated for a KERAAL table, :data:`POSTURES`). Every clip but the Acclaim ones
takes a YAML of labelled segments (:func:`eetorch.data.labels.read_segments_yaml`) beside it
(``<stem>.yaml``) or in ``labels_dir`` (the repository's ``conf/exercise_labels/``: the
marching clip's, HDM05's and KERAAL's). A clip without labels is listed in ``suite.json``
(``unlabelled``) and not rendered; a malformed label file is refused in one line naming it
(:class:`eetorch.data.labels.LabelFormatError`). A segment of one side (``side: l``) takes
that side for a one-sided (``unilateral``) catalogue exercise (``waving``), and is refused
for any other.

Clips from elsewhere (``extra_clips``, :func:`find_clips`' ``extra``): motion files outside
the clips folder, labelled in ``labels_dir``, listed after the folder's clips (so that their
views leave the others' as they were): the suite's default adds the mocap benchmark's
``cmu_13_26`` (its waves; ``../shared/data/bvh``), a clip of the mocap benchmark's dev split,
so that the suite has waves to tune on.

Split by clip (:data:`DEV_CLIPS`: to tune on; every other clip is ``test``, to report on).

A segment covers the clip's frames ``start_frame <= f < end_frame``
(:class:`eetorch.data.labels.Segment`); its session is that window, from the segment's first
frame to its last, resampled to the suite's frame rate (:func:`segment_window`). The joint
centres of a capture without a skeleton are resampled to that rate when it is loaded
(:meth:`CapturedClip.load`), so its frames are the sessions' (``truth.json``'s ``clip_fps``).

Everything is deterministic from the suite seed and the session names.
"""

from __future__ import annotations

import json
import logging
import tempfile
import time
import zlib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from eetorch.catalogue import catalogue_labels, get_exercise
from eetorch.data.labels import Segment, find_label_file, read_segments
from eetorch.data.legs import LEGS_FILE, write_legs
from eetorch.errors import ConfigError, InputError

log = logging.getLogger(__name__)

GENERATOR_VERSION = "synth-exercises-1"
"""Version of the captured-exercise suite generator (``suite.json`` ``generator``)."""

DEV_CLIPS: tuple[str, ...] = ("13_29", "14_14", "cmu_13_26")
"""Clips to tune on (split ``dev``); every other clip is ``test``."""

VIEWS: dict[str, tuple[float, float]] = {
    "front_standing": (0.0, 1.6),
    "oblique_seated": (-40.0, 1.05),
    "front_seated": (0.0, 1.05),
    "oblique_standing": (35.0, 1.6),
}
"""Camera views: name -> (azimuth from the subject's mean facing, degrees; height above the
floor, metres). Seated: a laptop or phone on a table at a seated person's eye height;
standing: a phone on a shelf at a standing person's."""

LABELS_DIR = Path(__file__).resolve().parents[2] / "conf" / "exercise_labels"
"""Label files of clips whose own folder has none (the marching clip's, HDM05's, KERAAL's)."""

KERAAL_GLOB = "*-Vicon-*.txt"
"""KERAAL's Vicon target tables (the data set's naming: ``G3-Vicon-CTK-P1T1-Unknown-C-0.txt``)."""

POSTURES: dict[str, str] = {"c3d": "standing", "keraal": "seated"}
"""The legs of a capture without them (:func:`eetorch.synth.mocap_figure.centre_skeleton`),
by source: HDM05's arm scene is done standing, KERAAL's exercise seated (docs/data.md)."""


def find_clips_dir(path: str | Path | None = "auto") -> Path:
    """The clips folder (``"auto"``: ``../shared/data/exercises`` next to the repository)."""
    if path is not None and str(path) != "auto":
        p = Path(path).expanduser()
        if not p.is_dir():
            raise FileNotFoundError(f"clips folder {p} not found")
        return p
    repo = Path(__file__).resolve().parents[2]
    for cand in (
        repo.parent / "shared" / "data" / "exercises",
        repo / "shared" / "data" / "exercises",
    ):
        if cand.is_dir():
            return cand
    raise FileNotFoundError("no clips folder found at ../shared/data/exercises; pass clips=DIR")


@dataclass(frozen=True)
class CapturedClip:
    """One clip of the clips folder.

    Attributes:
        name: the clip's stem (``13_29``, ``138_01``, ``HDM_bd_05-01_01_120``).
        motion: the ``.amc``, ``.bvh``, ``.c3d`` file or KERAAL ``.txt`` table.
        skeleton: the ``.asf`` of an AMC (``None`` otherwise).
        labels: its label file (``None``: unlabelled).
    """

    name: str
    motion: Path
    skeleton: Path | None
    labels: Path | None

    @property
    def split(self) -> str:
        return "dev" if self.name in DEV_CLIPS else "test"

    @property
    def source(self) -> str:
        """``"acclaim"``, ``"bvh"``, ``"c3d"`` (markers) or ``"keraal"`` (rigid targets)."""
        return {".amc": "acclaim", ".bvh": "bvh", ".c3d": "c3d"}.get(self.motion.suffix, "keraal")

    def load(self, fps: float | None = None):
        """The motion as a :class:`eetorch.data.bvh.BVH`; a capture without a skeleton as the
        figure of its joint centres (:func:`eetorch.synth.mocap_figure.centre_skeleton`, in
        :data:`POSTURES`), resampled to ``fps`` (``None``: its own rate)."""
        if self.source == "acclaim":
            from eetorch.data.acclaim import read_acclaim

            return read_acclaim(self.skeleton, self.motion)
        if self.source == "bvh":
            from eetorch.data.bvh import parse_bvh

            return parse_bvh(self.motion)
        from eetorch.synth.mocap_figure import centre_skeleton

        if self.source == "c3d":
            from eetorch.data.c3d import read_c3d_joints

            m = read_c3d_joints(self.motion)
            standard, hips, rate = m.standard, m.hips, m.fps
        else:
            from eetorch.data.keraal import read_keraal

            k = read_keraal(self.motion)
            standard, rate = k.standard, k.fps
            hips = np.stack([k.centres[f"{s}_hip"].positions for s in ("l", "r")], axis=1)
        return centre_skeleton(standard, hips, rate, posture=POSTURES[self.source],
                               out_fps=fps, path=self.motion)  # fmt: skip


def find_clips(
    clips_dir: str | Path,
    labels_dir: str | Path | None = LABELS_DIR,
    extra: Sequence[str | Path] = (),
) -> list[CapturedClip]:
    """The clips of ``clips_dir`` (see the module), in name order, then the ``extra`` ones.

    Acclaim and BVH clips first, then C3D files and KERAAL tables (so that adding a capture
    of a new kind leaves the others' views, :func:`plan_sessions`, as they were); ``extra``
    motion files (a BVH, C3D or KERAAL table elsewhere) last, each labelled beside it or in
    ``labels_dir``.

    Raises:
        InputError: ``clips_dir`` is not a folder, holds no clip, or an AMC has no ASF; an
            ``extra`` clip is missing or has no label file.
    """
    try:
        d = find_clips_dir(clips_dir)
    except FileNotFoundError as err:
        raise InputError(f"clips={clips_dir}: {err}") from None
    if labels_dir is not None and str(labels_dir) == "auto":
        labels_dir = LABELS_DIR
    out = []
    found = [sorted(d.glob(g)) for g in ("*.amc", "*.bvh", "*.c3d", KERAAL_GLOB)]
    for p in [p for group in found for p in group]:
        skel = None
        if p.suffix == ".amc":
            skel = d / f"{p.stem.split('_')[0]}.asf"
            if not skel.is_file():
                raise InputError(f"{p}: no skeleton {skel.name} beside it (an AMC needs its ASF)")
        labels = find_label_file(p)
        if labels is None and labels_dir is not None:
            labels = find_label_file(Path(labels_dir) / p.name)
        out.append(CapturedClip(p.stem, p, skel, labels))
    if not out:
        raise InputError(
            f"clips={clips_dir}: no clip (.amc, .bvh, .c3d or a KERAAL {KERAAL_GLOB} table)"
        )
    for e in extra:
        p = Path(e).expanduser()
        if not p.is_file():
            raise InputError(f"extra_clips: {p} not found")
        labels = find_label_file(p)
        if labels is None and labels_dir is not None:
            labels = find_label_file(Path(labels_dir) / p.name)
        if labels is None:
            raise InputError(f"extra_clips: {p} has no label file (beside it or in {labels_dir})")
        out.append(CapturedClip(p.stem, p, None, labels))
    return out


@dataclass(frozen=True)
class CapturedSession:
    """One session of the suite: a labelled segment of a clip seen from one view (``side``:
    the counted side of a one-sided exercise, ``None`` for the others)."""

    name: str
    split: str
    clip: str
    exercise: str
    segment: Segment
    view: str
    seed: int
    side: str | None = None

    @property
    def path(self) -> str:
        return f"{self.split}/{self.name}"


def _sub_seed(seed: int, name: str) -> int:
    return int(np.random.SeedSequence([int(seed), zlib.crc32(name.encode())]).generate_state(1)[0])


def segment_window(seg: Segment, fps: float) -> tuple[float, float]:
    """``(start, duration)`` seconds of a segment's session in a clip of ``fps``: from its
    first frame to its last (``end_frame - 1``)."""
    return seg.start_frame / fps, (seg.end_frame - 1 - seg.start_frame) / fps


def plan_sessions(
    clips: Sequence[CapturedClip],
    bvhs: dict[str, object],
    seed: int = 0,
    views: Sequence[str] = tuple(VIEWS),
    views_per_segment: int = 2,
    min_seconds: float = 1.0,
) -> tuple[list[CapturedSession], dict[str, list[str]]]:
    """The sessions of the suite and the labels skipped per clip.

    Segment ``j`` of the suite (over all clips in order) is seen from ``views[(j + i) % n]``,
    ``i < views_per_segment``, so that every view sees every kind of clip. Segments shorter
    than ``min_seconds`` are skipped (listed as ``"<label> (too short)"``). A segment's
    ``side`` is the counted side of its one-sided exercise (the session's name says it:
    ``<clip>_waving_l_<view>``); the catalogue's ``side`` where the segment gives none.

    Raises:
        InputError: a segment gives a side for an exercise that is not one-sided.
    """
    unknown = [v for v in views if v not in VIEWS]
    if unknown:
        raise ConfigError(
            f"views={list(views)} is invalid: {unknown[0]} is not one of {', '.join(VIEWS)}"
        )
    if not 1 <= views_per_segment <= len(views):
        raise ConfigError(
            f"views_per_segment={views_per_segment} is invalid: must be 1..{len(views)}"
        )
    sessions: list[CapturedSession] = []
    skipped: dict[str, list[str]] = {}
    j = 0
    for clip in clips:
        if clip.labels is None:
            continue
        bvh = bvhs[clip.name]
        segs = read_segments(clip.labels, bvh.fps, bvh.num_frames)
        kept, skip = catalogue_labels(segs)
        skipped[clip.name] = list(skip)
        seen: dict[str, int] = {}
        for seg, ex in kept:
            entry = get_exercise(ex)
            if seg.side is not None and entry.mode != "unilateral":
                raise InputError(
                    f"{clip.labels}: segment at {seg.start:g} s: side {seg.side} is for a "
                    f"one-sided exercise, {ex} is {entry.mode}"
                )
            side = (seg.side or entry.side) if entry.mode == "unilateral" else None
            if seg.duration < min_seconds:
                skipped[clip.name].append(f"{seg.exercise} at {seg.start:g} s (too short)")
                continue
            key = f"{ex}_{seg.side}" if seg.side is not None else ex
            k = seen.get(key, 0)
            seen[key] = k + 1
            base = f"{clip.name}_{key}" + (f"_{k + 1}" if k else "")
            for i in range(views_per_segment):
                view = views[(j + i) % len(views)]
                name = f"{base}_{view}"
                split = clip.split
                sessions.append(
                    CapturedSession(
                        name,
                        split,
                        clip.name,
                        ex,
                        seg,
                        view,
                        _sub_seed(seed, f"{split}/{name}"),
                        side,
                    )  # fmt: skip
                )
            j += 1
    return sessions, skipped


def _variant(s: CapturedSession, fps_src: float, size: tuple[int, int]):
    """The :class:`~eetorch.synth.mocap_suite.MocapVariant` that renders a session."""
    from eetorch.synth.mocap_suite import MocapVariant

    rng = np.random.default_rng(s.seed)
    az, height = VIEWS[s.view]
    start, duration = segment_window(s.segment, fps_src)
    return MocapVariant(
        name=s.name,
        split=s.split,
        clip=s.clip,
        tag="natural_on_spot",
        seconds=duration,
        start=start,
        size=size,
        azimuth=az + float(rng.uniform(-3.0, 3.0)),
        camera_height=height + float(rng.uniform(-0.05, 0.05)),
        camera_distance=float(rng.uniform(2.9, 3.5)),
        clothing=("striped", "plain", "low_contrast")[int(rng.integers(3))],
        background_clutter=int(rng.integers(0, 5)),
        light=(
            float(rng.uniform(-60, 60)),
            float(rng.uniform(25, 65)),
            float(rng.uniform(0.8, 1.1)),
        ),
        noise_sigma=float(rng.uniform(1.0, 3.0)),
        jpeg_quality=int(rng.integers(70, 90)) if rng.uniform() < 0.5 else None,
        seed=s.seed,
    )


def sequence_truth(seq_dir: str | Path, exercise: str, side: str | None = None) -> dict:
    """The truth of a rendered session (:func:`eetorch.synth.exercise_truth.session_truth`)
    from its own files: ``joints3d.npz``, ``mocap.npz`` (the hips and knees) and
    ``synth.json`` (the skeleton's naming, the frame rate); ``side``: the counted side of a
    one-sided exercise (``None``: the catalogue's)."""
    from eetorch.synth.exercise_truth import session_truth

    d = Path(seq_dir)
    fps = float(json.loads((d / "synth.json").read_text(encoding="utf-8"))["fps"])
    ex = get_exercise(exercise, side=side)
    return session_truth(_curves(d), fps, ex).to_dict()


def _write_video(seq_dir: Path, fps: float) -> Path:
    import cv2

    from eetorch.data.encode import open_writer

    files = sorted((seq_dir / "frames").glob("*.*"))
    first = cv2.imread(str(files[0]))
    h, w = first.shape[:2]
    path = seq_dir / "video.mp4"
    with open_writer(path, fps, (w, h), sync=False, crf=18) as vw:
        for f in files:
            vw.write(cv2.cvtColor(cv2.imread(str(f)), cv2.COLOR_BGR2RGB))
    return path


def write_exercise_suite(
    out_dir: str | Path,
    clips_dir: str | Path,
    seed: int = 0,
    *,
    labels_dir: str | Path | None = LABELS_DIR,
    fps: float = 25.0,
    size: tuple[int, int] = (320, 240),
    views: Sequence[str] = tuple(VIEWS),
    views_per_segment: int = 2,
    only: Sequence[str] | None = None,
    max_frames: int | None = None,
    video: bool = False,
    progress: bool = True,
    overwrite: bool = False,
    extra_clips: Sequence[str | Path] = (),
) -> list[Path]:
    """Render the captured-exercise suite: ``out_dir/<split>/<name>/`` and ``suite.json``.

    Args:
        out_dir: the suite directory.
        clips_dir: the folder of clips (:func:`find_clips`).
        seed: the suite seed (every session's appearance derives from it and its name).
        labels_dir: where label files of clips without one beside them are looked up.
        fps: frame rate of every session.
        size: ``(W, H)`` of the frames.
        views: the camera views used (:data:`VIEWS`).
        views_per_segment: sessions (views) per labelled segment.
        only: render only these sessions (names, ``split/name``, clip names or exercises);
            ``suite.json`` lists only what was rendered.
        max_frames: cut every session to this many frames (quick looks; the truth is that of
            the frames rendered).
        video: also write ``video.mp4`` (H.264) of every session's frames.
        progress: progress bars.
        overwrite: replace existing sessions.
        extra_clips: motion files outside ``clips_dir`` (:func:`find_clips`' ``extra``).

    Returns:
        The session directories written.

    Raises:
        InputError: no clips, a clip without its skeleton, a malformed label file.
        ConfigError: ``only`` matches no session, an unknown view.
    """
    from eetorch.data.bvh import write_bvh
    from eetorch.synth.mocap_suite import render_mocap_sequence

    out = Path(out_dir)
    clips = find_clips(clips_dir, labels_dir, extra_clips)
    bvhs = {c.name: c.load(fps) for c in clips if c.labels is not None}
    sessions, skipped = plan_sessions(clips, bvhs, seed, views, views_per_segment)
    if only is not None:
        # a clip name written bare on the command line (only=[13_30]) reaches here as the
        # YAML integer 1330: it matches the clip whose name without underscores it is
        want = {str(w) for w in only}
        ints = {str(w) for w in only if isinstance(w, int) and not isinstance(w, bool)}
        sessions = [
            s for s in sessions
            if want & {s.name, s.path, s.clip, s.exercise} or s.clip.replace("_", "") in ints
        ]  # fmt: skip
        if not sessions:
            raise ConfigError(
                f"only={list(only)} is invalid: no session of the suite matches (session names, "
                "split/name, clip names or exercises)"
            )
    written, index = [], []
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="eetorch-clips-") as tmp:
        for name in sorted({s.clip for s in sessions}):  # the renderer reads BVH files
            write_bvh(bvhs[name], Path(tmp) / f"{name}.bvh")
        for s in sessions:
            p = out / s.split / s.name
            v = _variant(s, bvhs[s.clip].fps, tuple(size))
            info = render_mocap_sequence(
                p, v, tmp, fps=fps, max_frames=max_frames, progress=progress, overwrite=overwrite
            )
            truth = sequence_truth(p, s.exercise, s.side)
            seg = s.segment
            truth["segment"] = {
                "label": seg.exercise,
                "start_s": round(seg.start, 4),
                "end_s": round(seg.end, 4),
                "start_frame": seg.start_frame,
                "end_frame": seg.end_frame,
                "clip_fps": bvhs[s.clip].fps,
            }
            if s.side is not None:
                truth["segment"]["side"] = s.side
            (p / "truth.json").write_text(json.dumps(truth, indent=2) + "\n", encoding="utf-8")
            pts = _leg_points(*_capture(p))  # the capture's legs, for the counter on them
            write_legs(p / LEGS_FILE, pts, np.ones(pts.shape[:2], dtype=bool))
            vid = None
            if video:
                vid = _write_video(p, fps).name
            elif (p / "video.mp4").exists() and overwrite:
                (p / "video.mp4").unlink()
            written.append(p)
            index.append(
                {
                    "path": s.path,
                    "name": s.name,
                    "split": s.split,
                    "clip": s.clip,
                    "exercise": s.exercise,
                    **({"side": s.side} if s.side is not None else {}),
                    "unit": truth["unit"],
                    "view": s.view,
                    "azimuth_deg": info["azimuth_deg"],
                    "camera_height_m": info["camera_height_m"],
                    "clothing": info["clothing"],
                    "num_frames": info["num_frames"],
                    "fps": fps,
                    "video": vid,
                    "count_true": truth["count"],
                    "truth": truth,
                }
            )
            log.info("%s: %s, %d true repetitions", s.path, s.exercise, truth["count"])
    splits: dict[str, list[str]] = {"dev": [], "test": []}
    for c in clips:
        if c.labels is not None:
            splits[c.split].append(c.name)
    suite = {
        "generator": GENERATOR_VERSION,
        "suite": "exercises",
        "seed": int(seed),
        "fps": fps,
        "image_size": [int(x) for x in size],
        "views": {k: {"azimuth_deg": a, "height_m": h} for k, (a, h) in VIEWS.items()},
        "splits": splits,
        "skipped_labels": skipped,
        "unlabelled": [c.name for c in clips if c.labels is None],
        "max_frames": max_frames,
        "render_seconds": round(time.perf_counter() - t0, 1),
        "sessions": index,
    }
    out.mkdir(parents=True, exist_ok=True)
    (out / "suite.json").write_text(json.dumps(suite, indent=2) + "\n", encoding="utf-8")
    return written


def truth_sheet(suite_dir: str | Path, path: str | Path) -> Path:
    """A PNG of every session's carrier curves (one row per labelled segment, its first view)
    with the truth's peaks and ranges of motion marked, to check the truth by eye."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    d = Path(suite_dir)
    suite = json.loads((d / "suite.json").read_text(encoding="utf-8"))
    rows, seen = [], set()
    for s in suite["sessions"]:
        key = (s["clip"], s["truth"]["segment"]["start_frame"])
        if key not in seen:
            seen.add(key)
            rows.append(s)
    fig, axs = plt.subplots(len(rows), 1, figsize=(12, 2.4 * len(rows)), squeeze=False)
    for ax, s in zip(axs[:, 0], rows):
        curves = _curves(d / s["path"])
        t = np.arange(s["num_frames"]) / s["fps"]
        ex = get_exercise(s["exercise"], side=s.get("side"))
        for c in ex.carriers():
            ax.plot(t, curves[c], label=c)
        if ex.contralateral:
            for side in ("l", "r"):
                ax.plot(t, curves[f"{side}_thigh_elevation"], "--", label=f"{side}_thigh_elevation")
        for r in s["truth"]["repetitions"]:
            for sd in r["sides"]:
                ax.plot(sd["peak_frame"] / s["fps"], sd["peak"], "kv")
                ax.annotate(f"{r['rep']}{sd['side']} {sd['rom']:.0f}",
                            (sd["peak_frame"] / s["fps"], sd["peak"]), fontsize=7)  # fmt: skip
        for p in s["truth"]["partial_s"]:
            ax.axvline(p, color="r", ls=":")
        ax.set_title(f"{s['path']}: {s['exercise']} ({s['unit']}), {s['count_true']} repetitions",
                     fontsize=9)  # fmt: skip
        ax.legend(fontsize=6, loc="upper right")
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out, dpi=70)
    plt.close(fig)
    return out


def _capture(seq_dir: Path) -> tuple[np.ndarray, np.ndarray, list[str], str]:
    """A rendered session's ``(standard joints, capture positions, their names, naming)``."""
    info = json.loads((seq_dir / "synth.json").read_text(encoding="utf-8"))
    with np.load(seq_dir / "joints3d.npz") as z:
        standard = z["joints3d"]
    with np.load(seq_dir / "mocap.npz") as z:
        pos, names = z["positions"], [str(n) for n in z["joint_names"]]
    return standard, pos, names, info["convention"]


def _curves(seq_dir: Path) -> dict[str, np.ndarray]:
    """The carrier curves of a rendered session (the legs' from ``mocap.npz``)."""
    return _carriers(*_capture(seq_dir))


def _hips_knees(positions, names, convention: str) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """``{"hip": (left, right), "knee": (left, right)}`` joint centres ``(T, 3)`` of a capture."""
    from eetorch.data.bvh import side_name
    from eetorch.synth.mocap_figure import LANDMARKS

    conv = LANDMARKS[convention]
    return {
        k: tuple(positions[:, names.index(side_name(str(conv[k]), s))] for s in ("l", "r"))
        for k in ("hip", "knee")
    }


def _carriers(standard, positions, names, convention: str) -> dict[str, np.ndarray]:
    from eetorch.synth.exercise_truth import capture_carriers

    j = _hips_knees(positions, names, convention)
    return capture_carriers(standard, j["hip"], j["knee"])


def _leg_points(standard, positions, names, convention: str) -> np.ndarray:
    """The capture's points of :data:`eetorch.angles.LEG_POINTS` ``(T, 6, 3)``: the standard
    joints' shoulders, the capture's hips and knees."""
    from eetorch.joints import STANDARD_JOINTS

    j = _hips_knees(positions, names, convention)
    sh = [standard[:, STANDARD_JOINTS.index(f"{s}_shoulder")] for s in ("l", "r")]
    return np.stack([*sh, *j["hip"], *j["knee"]], axis=1)


def segment_truth(bvh, seg: Segment, exercise: str, fps: float = 25.0) -> dict:
    """The truth of a segment of ``bvh`` as a session at ``fps`` would hold it, without
    rendering (the capture's own proportions, on the spot): what the suite writes, up to the
    session's body shape."""
    from eetorch.synth.exercise_truth import session_truth
    from eetorch.synth.mocap_figure import mocap_clip

    start, duration = segment_window(seg, bvh.fps)
    c = mocap_clip(bvh, start, duration, fps=fps, on_spot=True)
    curves = _carriers(c.standard, c.positions, list(c.bvh.names), c.convention)
    ex = get_exercise(exercise, side=seg.side)
    return session_truth(curves, fps, ex).to_dict()


__all__ = [
    "DEV_CLIPS",
    "GENERATOR_VERSION",
    "KERAAL_GLOB",
    "LABELS_DIR",
    "POSTURES",
    "VIEWS",
    "CapturedClip",
    "CapturedSession",
    "find_clips",
    "find_clips_dir",
    "plan_sessions",
    "segment_truth",
    "segment_window",
    "sequence_truth",
    "truth_sheet",
    "write_exercise_suite",
]
