"""Clinical angles: constructed poses with known rotations (scipy), and the body model's FK."""

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation as Rot

from eetorch.angles import ANGLE_NAMES, clinical_angles
from eetorch.joints import STANDARD_JOINTS

J = {n: i for i, n in enumerate(STANDARD_JOINTS)}
X, Y, Z = np.eye(3)


def make_pose(
    yaw=0.0,
    trunk=None,
    neck=None,
    arms=None,
    elbows=(0.0, 0.0),
    rotations=(0.0, 0.0),
    pelvis=(0.3, -0.2, 1.0),
):
    """Standard joints (10, 3) from rotations: body yaw about world z, then trunk, neck, arms.

    ``trunk``/``neck``: scipy Rotations in the body frame (x forward, y left, z up).
    ``arms``: per side a Rotation swinging the hanging upper arm (-z); ``elbows`` bend the
    forearm towards the upper arm's +x; ``rotations`` turn the forearm about the upper arm's
    axis (+ internal) before the swing.
    """
    body = Rot.from_euler("z", yaw, degrees=True)
    trunk = trunk or Rot.identity()
    neck = neck or Rot.identity()
    arms = arms or (Rot.identity(), Rot.identity())
    Rt = body * trunk
    p = np.zeros((10, 3))
    p[J["pelvis"]] = pelvis
    p[J["thorax"]] = p[J["pelvis"]] + Rt.apply(0.5 * Z)
    p[J["neck"]] = p[J["thorax"]] + (Rt * neck).apply(0.1 * Z)
    p[J["head"]] = p[J["neck"]] + (Rt * neck).apply(0.1 * Z)
    for k, (side, s) in enumerate((("l", 1.0), ("r", -1.0))):
        sh = p[J["thorax"]] + Rt.apply(0.18 * s * Y)
        Ra = Rt * arms[k]
        el = sh + Ra.apply(-0.29 * Z)
        e = np.radians(elbows[k])
        f_local = np.array([np.sin(e), 0.0, -np.cos(e)])
        twist = Rot.from_rotvec(-Z * np.radians(s * rotations[k]))  # + internal about -z
        wr = el + (Ra * twist).apply(0.26 * f_local)
        p[J[f"{side}_shoulder"]], p[J[f"{side}_elbow"]], p[J[f"{side}_wrist"]] = sh, el, wr
    return p


def angles_of(*poses, **kw):
    return clinical_angles(np.stack(poses), **kw)


def test_names_and_shapes():
    a = angles_of(make_pose(), make_pose(yaw=30))
    assert tuple(a) == ANGLE_NAMES
    assert all(v.shape == (2,) for v in a.values())


def test_shape_errors():
    with pytest.raises(ValueError, match=r"joints must be \(T, 10, 3\)"):
        clinical_angles(np.zeros((4, 9, 3)))
    with pytest.raises(ValueError, match="theta"):
        clinical_angles(np.stack([make_pose()]), theta=np.zeros((2, 3)), dof_names=["a"] * 3)


@pytest.mark.parametrize("yaw", [-90.0, 0.0, 37.0])
@pytest.mark.parametrize("flex", [-40.0, 30.0, 90.0, 150.0])
def test_shoulder_flexion_in_sagittal_plane(yaw, flex):
    # flexion: rotation about the body's -y (the arm swings forward)
    arm = Rot.from_rotvec(-Y * np.radians(flex))
    a = angles_of(make_pose(yaw=yaw, arms=(arm, arm), trunk=Rot.from_euler("y", 10, degrees=True)))
    for s in "lr":
        assert a[f"{s}_shoulder_flexion"][0] == pytest.approx(flex, abs=1e-9)
        assert a[f"{s}_shoulder_elevation"][0] == pytest.approx(abs(flex), abs=1e-9)
        assert a[f"{s}_shoulder_plane"][0] == pytest.approx(90.0 if flex > 0 else -90.0, abs=1e-9)
    assert a["trunk_flexion"][0] == pytest.approx(10.0, abs=1e-9)
    if abs(flex) >= 60:  # not measurable in the frontal plane
        assert np.isnan(a["l_shoulder_abduction"][0])


@pytest.mark.parametrize("abd", [-20.0, 45.0, 90.0, 167.0])
def test_shoulder_abduction_in_frontal_plane(abd):
    left = Rot.from_rotvec(X * np.radians(abd))  # left arm out to the left (+y)
    right = Rot.from_rotvec(-X * np.radians(abd))
    a = angles_of(make_pose(yaw=-90, arms=(left, right)))
    for s in "lr":
        assert a[f"{s}_shoulder_abduction"][0] == pytest.approx(abd, abs=1e-9)
        plane = a[f"{s}_shoulder_plane"][0]
        assert abs(plane) == pytest.approx(0.0 if abd > 0 else 180.0, abs=1e-9)
    if abd >= 90:  # overhead in the frontal plane: no sagittal reading
        assert np.isnan(a["l_shoulder_flexion"][0]) and np.isnan(a["r_shoulder_flexion"][0])
    else:
        assert a["l_shoulder_flexion"][0] == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("past", [5.0, 30.0, 60.0])
def test_an_arm_past_the_vertical_reads_over_180_not_wrapped(past):
    """Raised past the vertical (across overhead in the frontal plane, or back overhead in the
    sagittal one), the arm reads 180 + ``past``: continuous through the vertical, so that a
    repetition that crosses it has its true range (wrapped, -180 + past, it read 300 deg)."""
    deg = 180.0 + past
    left = Rot.from_rotvec(X * np.radians(deg))
    right = Rot.from_rotvec(-X * np.radians(deg))
    a = angles_of(make_pose(yaw=-90, arms=(left, right)))
    for s in "lr":
        assert a[f"{s}_shoulder_abduction"][0] == pytest.approx(deg, abs=1e-9)
        assert a[f"{s}_shoulder_elevation"][0] == pytest.approx(180.0 - past, abs=1e-9)
    arm = Rot.from_rotvec(-Y * np.radians(deg))
    a = angles_of(make_pose(arms=(arm, arm)))
    for s in "lr":
        assert a[f"{s}_shoulder_flexion"][0] == pytest.approx(deg, abs=1e-9)
    # below the shoulder the negative readings stay: adduction and extension
    arm = Rot.from_rotvec(-Y * np.radians(-40.0))
    assert angles_of(make_pose(arms=(arm, arm)))["l_shoulder_flexion"][0] == pytest.approx(-40.0)


@pytest.mark.parametrize("elbow", [0.0, 25.0, 90.0, 140.0])
def test_elbow_flexion(elbow):
    arm = Rot.from_euler("xy", [20, -35], degrees=True)
    a = angles_of(make_pose(yaw=12, arms=(arm, arm), elbows=(elbow, elbow / 2)))
    assert a["l_elbow_flexion"][0] == pytest.approx(elbow, abs=1e-6)
    assert a["r_elbow_flexion"][0] == pytest.approx(elbow / 2, abs=1e-6)


@pytest.mark.parametrize("rot", [-80.0, -30.0, 0.0, 45.0])
@pytest.mark.parametrize("pose", ["side", "abducted", "flexed"])
def test_shoulder_rotation(rot, pose):
    if pose == "side":
        arms = (Rot.identity(), Rot.identity())
    elif pose == "abducted":
        arms = (Rot.from_rotvec(X * np.pi / 2), Rot.from_rotvec(-X * np.pi / 2))
    else:
        arms = (Rot.from_rotvec(-Y * np.radians(70)),) * 2
    a = angles_of(make_pose(yaw=-90, arms=arms, elbows=(90.0, 90.0), rotations=(rot, rot)))
    assert a["l_shoulder_rotation"][0] == pytest.approx(rot, abs=1e-6)
    assert a["r_shoulder_rotation"][0] == pytest.approx(rot, abs=1e-6)


def test_shoulder_rotation_external_abducted_points_forearm_up():
    left = Rot.from_rotvec(X * np.pi / 2)
    p = make_pose(yaw=0, arms=(left, Rot.identity()), elbows=(90, 90), rotations=(-90, 0))
    forearm = p[J["l_wrist"]] - p[J["l_elbow"]]
    assert forearm / np.linalg.norm(forearm) == pytest.approx(Z, abs=1e-9)
    assert angles_of(p)["l_shoulder_rotation"][0] == pytest.approx(-90.0, abs=1e-9)


def test_shoulder_rotation_needs_a_bent_elbow():
    a = angles_of(make_pose(elbows=(5.0, 30.0), rotations=(20, 20)))
    assert np.isnan(a["l_shoulder_rotation"][0])
    assert a["r_shoulder_rotation"][0] == pytest.approx(20.0, abs=1e-6)


@pytest.mark.parametrize("lean", [-15.0, 20.0])
def test_trunk_and_neck_flexion(lean):
    a = angles_of(
        make_pose(
            yaw=70,
            trunk=Rot.from_euler("y", lean, degrees=True),
            neck=Rot.from_euler("y", 25, degrees=True),
        ),
        make_pose(
            yaw=70,
            trunk=Rot.from_rotvec(-X * np.radians(lean)),
            neck=Rot.from_rotvec(-X * np.radians(12)),
        ),
    )
    assert a["trunk_flexion"][0] == pytest.approx(lean, abs=1e-9)
    assert a["trunk_lateral_flexion"][0] == pytest.approx(0.0, abs=1e-9)
    assert a["neck_flexion"][0] == pytest.approx(25.0, abs=1e-9)
    # lateral bend about -x: to the left for positive angles
    assert a["trunk_lateral_flexion"][1] == pytest.approx(lean, abs=1e-9)
    assert a["trunk_flexion"][1] == pytest.approx(0.0, abs=1e-9)
    assert a["neck_lateral_flexion"][1] == pytest.approx(12.0, abs=1e-9)


def test_trunk_rotation_from_positions_and_neck_rotation_needs_theta():
    poses = [make_pose(yaw=-90, trunk=Rot.from_euler("z", r, degrees=True)) for r in (0, 30, -20)]
    a = angles_of(*poses)
    assert a["trunk_rotation"] == pytest.approx([0.0, 30.0, -20.0], abs=1e-9)
    assert np.isnan(a["neck_rotation"]).all()
    names = ["spine_1_rotation", "spine_2_rotation", "neck_rotation", "head_rotation", "x"]
    theta = np.radians([[10, 5, 20, 10, 99], [0, 0, -30, -6, 0], [1, 1, 0, 0, 0]])
    b = angles_of(*poses, theta=theta, dof_names=names)
    assert b["trunk_rotation"] == pytest.approx([15.0, 0.0, 2.0])
    assert b["neck_rotation"] == pytest.approx([30.0, -36.0, 0.0])


def test_matches_body_model_joint_angles():
    """Independent reference: the body model's FK with single-plane shoulder motions."""
    from eetorch.body import BodyModel

    body = BodyModel(dtype=torch.float64)
    rng = np.random.default_rng(0)
    T = 20
    th = torch.zeros(T, body.dof, dtype=torch.float64)
    col = {n: i for i, n in enumerate(body.dof_names)}
    flex = rng.uniform(-40, 150, T)
    elbow = rng.uniform(25, 140, T)
    rot = rng.uniform(-60, 60, T)
    yaw = rng.uniform(-180, 180, T)
    spin = rng.uniform(-40, 40, T)
    th[:, col["root_yaw"]] = torch.as_tensor(np.radians(yaw))
    th[:, col["root_tz"]] = 1.0
    th[:, col["l_shoulder_flexion"]] = torch.as_tensor(np.radians(flex))
    th[:, col["l_elbow_flexion"]] = torch.as_tensor(np.radians(elbow))
    th[:, col["l_shoulder_rotation"]] = torch.as_tensor(np.radians(rot))
    th[:, col["r_shoulder_abduction"]] = torch.as_tensor(np.radians(flex.clip(0, None)))
    th[:, col["r_elbow_flexion"]] = torch.as_tensor(np.radians(elbow))
    for k in range(1, 6):
        th[:, col[f"spine_{k}_rotation"]] = torch.as_tensor(np.radians(spin / 5))
    pts = body.points(th)[:, body.standard_index].numpy()
    a = clinical_angles(pts)
    b = clinical_angles(pts, theta=th.numpy(), dof_names=body.dof_names)
    ok = ~np.isnan(a["l_shoulder_flexion"])
    assert ok.sum() >= 15
    assert a["l_shoulder_flexion"][ok] == pytest.approx(flex[ok], abs=1e-6)
    assert a["l_elbow_flexion"] == pytest.approx(elbow, abs=1e-6)
    assert a["l_shoulder_rotation"] == pytest.approx(rot, abs=1e-6)
    assert a["r_shoulder_abduction"] == pytest.approx(flex.clip(0, None), abs=1e-6)
    assert a["r_elbow_flexion"] == pytest.approx(elbow, abs=1e-6)
    # trunk rotation: the positions (shoulder line against frame 0's heading, which is the
    # root yaw plus spine rotation of frame 0); with heading0 = the pelvis heading they agree
    h0 = np.array([np.cos(np.radians(yaw[0] + 90)), np.sin(np.radians(yaw[0] + 90)), 0.0])
    rel = (yaw + spin) - (yaw[0] + spin[0])
    assert a["trunk_rotation"] == pytest.approx((rel + 180) % 360 - 180, abs=1e-6)
    assert b["trunk_rotation"] == pytest.approx(spin, abs=1e-9)
    assert clinical_angles(pts, heading0=h0)["trunk_rotation"][0] == pytest.approx(
        spin[0], abs=1e-6
    )


@pytest.mark.parametrize("tilt", [0.0, 35.0, 120.0])
def test_trunk_inclination_and_elevation_against_the_trunk_axis(tilt):
    """Trunk inclination is the trunk axis against +z in any direction; shoulder elevation is
    the humerus against the downward trunk axis, whichever way the trunk leans."""
    from eetorch.angles import elbow_flexion, shoulder_elevation, trunk_inclination

    axis = Rot.from_euler("z", 40, degrees=True).apply(X)  # a diagonal, horizontal axis
    lean = Rot.from_rotvec(axis * np.radians(tilt))
    abd = Rot.from_rotvec(X * np.radians(-50.0))  # the left arm out 50 degrees to the side
    p = make_pose(yaw=25, trunk=lean, arms=(abd, Rot.identity()), elbows=(70.0, 0.0))[None]
    assert trunk_inclination(p)[0] == pytest.approx(tilt, abs=1e-6)
    np.testing.assert_allclose(shoulder_elevation(p, "l"), [50.0], atol=1e-6)
    np.testing.assert_allclose(shoulder_elevation(p, "r"), [0.0], atol=1e-5)  # hanging
    a = clinical_angles(p)
    assert a["l_shoulder_elevation"][0] == pytest.approx(50.0, abs=1e-6)
    assert a["l_elbow_flexion"][0] == elbow_flexion(p, "l")[0] == pytest.approx(70.0, abs=1e-6)
    with pytest.raises(ValueError, match="side must be 'l' or 'r'"):
        shoulder_elevation(p, "left")
    with pytest.raises(ValueError, match="side must be 'l' or 'r'"):
        elbow_flexion(p, "x")


def test_the_fast_vector_helpers_equal_numpys_bit_for_bit():
    """The per-frame helpers of the live loop: the same numbers as np.cross and np.linalg.norm."""
    from eetorch.angles import _cross, _unit

    rng = np.random.default_rng(5)
    a, b = rng.normal(size=(2, 40, 3))
    assert np.array_equal(_cross(a, b), np.cross(a, b))
    assert np.array_equal(_unit(a), a / np.linalg.norm(a, axis=-1, keepdims=True))


def test_load_run_finds_the_default_sequence_where_the_run_tracked_it(tmp_path, caplog):
    """A run of the embedded default sequence (``sequence.path`` null) is analysed against the
    directory it was tracked from (``metrics.json``'s ``sequence_path``), never a default
    rendered again; without that key it is analysed without truth, and says so."""
    import json

    from eetorch.exercise.analysis import load_run

    run = tmp_path / "run"
    (run / ".hydra").mkdir(parents=True)
    np.savez(
        run / "poses.npz", joints3d=np.zeros((3, 10, 3)), joint_names=np.array(STANDARD_JOINTS)
    )
    (run / ".hydra" / "config.yaml").write_text("sequence:\n  path: null\n")
    where = tmp_path / "cache" / "default-x"
    (run / "metrics.json").write_text(json.dumps({"sequence_path": str(where)}))
    assert load_run(run)["sequence_path"] == where
    (run / "metrics.json").write_text(json.dumps({}))
    with caplog.at_level("WARNING", logger="eetorch.exercise.analysis"):
        assert load_run(run)["sequence_path"] is None
    assert "sequence_path" in caplog.text and "without its ground truth" in caplog.text
