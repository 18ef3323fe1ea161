"""Following the given person where another is in view (eetorch.detect.subject)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from eetorch.data import load_sequence
from eetorch.detect.sequence import detect_keypoints
from eetorch.detect.subject import initial_region, is_subject, region_of_joints
from eetorch.joints import STANDARD_JOINTS
from eetorch.metrics import project_points
from eetorch.synth.default import default_sequence


def test_region_and_identity_test():
    uv = np.zeros((10, 2))
    ix = {n: STANDARD_JOINTS.index(n) for n in STANDARD_JOINTS}
    uv[ix["pelvis"]] = (100, 200)
    uv[ix["thorax"]] = (100, 140)
    uv[ix["l_shoulder"]] = (120, 140)
    uv[ix["r_shoulder"]] = (80, 140)
    uv[ix["head"]] = (100, 110)
    r = region_of_joints(uv)
    np.testing.assert_allclose(r, [100.0, 155.0, 90.0])
    assert is_subject(r + [40, 0, 0], r)  # within half a height
    assert not is_subject(r + [50, 0, 0], r)
    assert not is_subject(r * [1, 1, 2.5], r)  # far larger: someone nearer the camera
    assert not is_subject(None, r)
    uv[ix["head"]] = np.nan
    assert region_of_joints(uv) is None


@pytest.fixture(scope="module")
def two_people():
    """The embedded default sequence's frames beside their mirror image (a second person), and
    the truth of each person in the composite's pixels."""
    seq = load_sequence(default_sequence())
    T = 6
    frames = [np.ascontiguousarray(np.hstack([f, f[:, ::-1]])) for f in
              (seq.frames[i] for i in range(T))]  # fmt: skip
    uv = project_points(seq.camera, seq.gt_joints[:T])  # (T, 10, 2)
    W = seq.image_size[0]
    mirror = uv.copy()
    mirror[..., 0] = 2 * W - 1 - uv[..., 0]
    return seq, frames, {"left": uv, "right": mirror}


def test_follower_stays_on_the_given_person(two_people):
    """Whichever of the two MediaPipe locks onto, the follower given the other person's first
    region detects that person in every frame (its wrists and shoulders within 25 px of their
    truth: a crop detected afresh is less precise than MediaPipe tracking), where MediaPipe
    alone stays on the first."""
    seq, frames, truth = two_people
    plain = detect_keypoints(frames)
    joints = [STANDARD_JOINTS.index(n) for n in ("l_shoulder", "r_shoulder", "l_wrist", "r_wrist")]

    def err(kp, who):  # mean over the joints, per frame; the mirror's left is the right
        t = truth[who]
        e1 = np.linalg.norm(kp.uv[:, joints] - t[:, joints], axis=-1).mean(-1)
        sw = [STANDARD_JOINTS.index(n) for n in ("r_shoulder", "l_shoulder", "r_wrist", "l_wrist")]
        e2 = np.linalg.norm(kp.uv[:, joints] - t[:, sw], axis=-1).mean(-1)
        return np.minimum(e1, e2)

    chosen = "left" if np.nanmean(err(plain, "left")) < np.nanmean(err(plain, "right")) else "right"
    other = "right" if chosen == "left" else "left"
    assert np.all(err(plain, chosen) < 15.0)
    assert np.all(err(plain, other) > 100.0)
    region = region_of_joints(truth[other][0])
    follow = detect_keypoints(frames, follow_subject=True, subject_region=tuple(region))
    assert follow.detected.all()
    assert np.all(err(follow, other) < 25.0), err(follow, other)
    assert np.all(err(follow, chosen) > 100.0)
    assert follow.settings["follow_subject"] is True
    # the first person found is the subject where no region is given: MediaPipe's own choice
    first = detect_keypoints(frames, follow_subject=True)
    np.testing.assert_allclose(first.uv, plain.uv)


def test_initial_region_is_the_projected_first_pose(two_people):
    seq = two_people[0]
    r = initial_region(seq.camera, seq.initial_joints)
    uv = project_points(seq.camera, seq.initial_joints[None])[0]
    np.testing.assert_allclose(r, region_of_joints(uv), atol=0.06)
    half = initial_region(seq.camera, seq.initial_joints, factor=2.0)
    np.testing.assert_allclose(half, np.asarray(r) / 2, atol=0.1)


def test_the_stream_detector_follows_as_the_batch_does(two_people):
    """The live path's detector (``eetorch.session.stream.detector_settings`` from conf/keypoints, the
    camera and the first pose, then ``detector_worker``) gives the batch follower's detections
    frame by frame, bit for bit; with ``follow_subject: false`` it is plain MediaPipe."""
    from eetorch.camera import Camera
    from eetorch.detect.subject import SubjectDetector
    from eetorch.session.stream import detector_settings, detector_worker

    seq, frames, truth = two_people
    # a camera and first pose whose projection is the mirrored person's region
    W = seq.image_size[0]
    K = np.asarray(seq.camera_dict["K"], dtype=float)
    R = np.asarray(seq.camera_dict["R"], dtype=float)
    t = np.asarray(seq.camera_dict["t"], dtype=float)
    flip = np.diag([-1.0, 1.0, 1.0])  # x -> 2W - 1 - x through the intrinsics
    K2 = K.copy()
    K2[0, 2] = 2 * W - 1 - K[0, 2]
    cam = Camera.from_arrays(
        K2, flip @ R, flip @ t, None, (2 * W, seq.image_size[1]), torch.float64
    )
    region = initial_region(cam, seq.initial_joints)
    np.testing.assert_allclose(region, region_of_joints(truth["right"][0]), atol=0.06)
    settings = detector_settings({"follow_subject": True}, cam, seq.initial_joints)
    assert settings["subject_region"] == region
    batch = detect_keypoints(frames, follow_subject=True, subject_region=tuple(region))
    with detector_worker("inline", **settings) as worker:
        rows = []
        for f in frames:
            worker.submit(f)
            rows.append(worker.result().uv[0])
        assert isinstance(worker._det, SubjectDetector)
    np.testing.assert_array_equal(np.stack(rows), batch.uv)
    assert "subject_region" not in detector_settings(
        {"follow_subject": False}, cam, seq.initial_joints
    )
