"""Keep-out volumes (kinrel.workspace.keepout) and their use in maps and study files.

References: a standard-DH product written here from the textbook formula (checked against
kinrel's FK at the tool), point-in-cylinder / point-in-box tests in plain NumPy, and the
robot's DH table itself for the column's size.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from kinrel import KinrelError
from kinrel.geometry.kinematics import fk
from kinrel.geometry.robots import get_robot
from kinrel.study.files import load_study, parse_keep_out, parse_study
from kinrel.workspace.keepout import KeepOut, KeepOutBox, arm_points, robot_keep_out

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
DEMO = EXAMPLES / "fanuc_lrmate200id7l_insertion.toml"


def _dh_frames(model, q_user):
    """World origins of the frames after joints 1..n (standard DH: Rz(theta) Tz(d) Tx(a) Rx(alpha)), one q."""
    qm = model.coupling @ np.asarray(q_user, float)
    T = np.array(model.base, float)
    out = []
    for i in range(model.n):
        th = qm[i] + model.offset[i]
        ct, st = np.cos(th), np.sin(th)
        ca, sa = np.cos(model.alpha[i]), np.sin(model.alpha[i])
        A = np.array([[ct, -st * ca, st * sa, model.a[i] * ct],
                      [st, ct * ca, -ct * sa, model.a[i] * st],
                      [0, sa, ca, model.d[i]],
                      [0, 0, 0, 1.0]])
        T = T @ A
        out.append(T.copy())
    return out


Q = np.radians([[0, 25, 0, 0, -90, 0], [30, -20, -30, 40, -60, 10], [-120, 50, 20, 0, -110, 200]])


def test_arm_points_are_the_dh_frames_and_the_tool_point():
    model = load_study(DEMO).model
    pts, first_arm = arm_points(model, Q)
    step = 1 + 4
    for m, q in enumerate(Q):
        frames = _dh_frames(model, q)
        # the hand-written DH product with the model's tool is kinrel's FK: the reference is right
        np.testing.assert_allclose(frames[-1] @ model.tool, fk(model, q), atol=1e-12)
        for k, T in enumerate(frames):
            np.testing.assert_allclose(pts[m, k * step], T[:3, 3], atol=1e-12)
        np.testing.assert_allclose(pts[m, -1], (frames[-1] @ model.tool)[:3, 3], atol=1e-12)
        # the points between two knots are on the segment
        a, b = pts[m, 0], pts[m, step]
        for s, p in zip(np.linspace(0, 1, 6)[1:-1], pts[m, 1:step]):
            np.testing.assert_allclose(p, a + s * (b - a), atol=1e-12)
    np.testing.assert_allclose(pts[:, first_arm], [_dh_frames(model, q)[1][:3, 3] for q in Q], atol=1e-12)


def test_column_floor_and_box_membership_in_closed_form():
    k = KeepOut(column_axis=(0.0, 0.0, 0.0), column_radius=0.15, column_bottom=-0.33, column_top=0.1, floor=-0.33,
                boxes=(KeepOutBox((0.5, 0.5, 0.0), (0.6, 0.7, 0.2), "b"),))
    p = np.array([[0.1, 0.1, 0.0], [0.1, 0.1, 0.2], [0.2, 0.0, 0.0], [0.0, 0.0, -0.4], [0.55, 0.6, 0.1],
                  [0.55, 0.6, 0.3]])
    r = np.hypot(p[:, 0], p[:, 1])
    want_col = (r < 0.15) & (p[:, 2] >= -0.33) & (p[:, 2] <= 0.1)
    np.testing.assert_array_equal(k.in_column(p), want_col)
    np.testing.assert_array_equal(k.over_column(p), (r < 0.15) & (p[:, 2] >= -0.33))
    want = want_col | (p[:, 2] < -0.33) | np.all((p >= [0.5, 0.5, 0.0]) & (p <= [0.6, 0.7, 0.2]), axis=1)
    np.testing.assert_array_equal(k.contains(p), want)
    with pytest.raises(KinrelError, match="lower < upper"):
        KeepOutBox((0, 0, 0), (1, -1, 1), "bad")


def test_robot_keep_out_from_the_dh_table():
    model = get_robot("fanuc_lrmate200id7l")
    k = robot_keep_out(model, floor=-0.33)
    assert k.column_radius == pytest.approx(abs(model.a[0]) + 0.1)  # |a_1| + 100 mm
    shoulder = _dh_frames(model, np.zeros(6))[0][:3, 3]
    assert k.column_top == pytest.approx(shoulder[2] + 0.1) and k.floor == -0.33 and k.column_bottom == -0.33
    assert "robot column r = 150 mm" in k.describe()


def test_robot_keep_out_of_a_general_frame_robot():
    # URDF-style frames, a tilted first origin and a base off the World origin: the frame after
    # J1 at zero is base @ origin_1 (the joint's motion is the identity there)
    from kinrel.geometry.model import RobotModel
    from kinrel.geometry.rotations import make_transform, rotx

    base = make_transform(None, [0.3, -0.2, 0.05])
    o1 = make_transform(rotx(0.3), [0.07, 0.02, 0.33])
    origins = np.array([o1, make_transform(None, [0.0, 0.0, 0.4])])
    m = RobotModel("two_frames", "frame", origins=origins, axes=np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0]]), base=base)
    k = robot_keep_out(m)
    shoulder = (base @ o1)[:3, 3]
    assert k.column_radius == pytest.approx(np.hypot(0.07, 0.02) + 0.1)
    assert k.column_top == pytest.approx(shoulder[2] + 0.1)
    assert k.column_axis == pytest.approx((0.3, -0.2, 0.05))


def test_collisions_of_the_arm():
    model = load_study(DEMO).model
    q_ok = np.radians([0, 25, 0, 0, -90, 0])  # "medium": tool 0.66 m out, above the floor
    tcp = fk(model, q_ok)[:3, 3]
    base = robot_keep_out(model, floor=-0.33)
    assert not base.collides(model, q_ok[None])[0]
    # a box around the tool point
    box = KeepOutBox(tuple(tcp - 0.01), tuple(tcp + 0.01), "fixture")
    assert robot_keep_out(model, floor=-0.33, boxes=(box,)).collides(model, q_ok[None])[0]
    # the floor raised above the tool point
    assert robot_keep_out(model, column=False, floor=float(tcp[2]) + 0.01).collides(model, q_ok[None])[0]
    # arm reaching down: J2 forward, the tool below the mounting face
    q_low = np.radians([0, 90, -30, 0, -60, 0])
    assert fk(model, q_low)[2, 3] < -0.33 and base.collides(model, q_low[None])[0]
    # the tool point over the J1 axis (at any height): excluded; NaN rows (unreachable) are not collisions
    k = KeepOut(column_axis=(float(tcp[0]), float(tcp[1]), 0.0), column_radius=0.02, column_bottom=-1.0,
                column_top=-0.5)
    assert k.collides(model, np.vstack([q_ok, np.full(6, np.nan)])).tolist() == [True, False]
    # self-collision: with a link radius beyond the wrist's distance from the upper arm, always
    pts, first = arm_points(model, q_ok[None])
    a, b = pts[0, 0], pts[0, first]
    far = pts[0, 3 * 5:]
    t = np.clip((far - a) @ (b - a) / ((b - a) @ (b - a)), 0, 1)
    dmin = np.linalg.norm(far - (a + t[:, None] * (b - a)), axis=1).min()
    assert KeepOut(link_radius=0.51 * dmin).collides(model, q_ok[None])[0]
    assert not KeepOut(link_radius=0.49 * dmin).collides(model, q_ok[None])[0]


def _raw_with_keep_out(keep):
    import tomllib

    raw = tomllib.loads(DEMO.read_text(encoding="utf-8"))
    raw["map"]["keep_out"] = keep
    return raw


@pytest.mark.parametrize("keep, match", [
    ({"colum_radius_mm": 100}, r"map\.keep_out: unknown field\(s\) colum_radius"),
    ({"robot": "yes"}, r"map\.keep_out\.robot: expected true or false"),
    ({"column_radius_mm": -5}, r"map\.keep_out\.column_radius_mm: expected a length > 0"),
    ({"floor": -330}, r"map\.keep_out\.floor: give the unit in the key"),
    ({"boxes": {"lower_mm": [0, 0, 0]}}, r"map\.keep_out\.boxes: expected a list of tables"),
    ({"boxes": [{"lower_mm": [0, 0, 0]}]}, r"map\.keep_out\.boxes\[0\]: missing upper_mm"),
    ({"boxes": [{"lower_mm": [0, 0, 0], "upper_mm": [1, -1, 1]}]}, r"map\.keep_out\.boxes\[0\]: expected lower_mm < upper_mm"),
    ({"boxes": [{"lower_mm": [0, 0], "upper_mm": [1, 1, 1]}]}, r"map\.keep_out\.boxes\[0\]\.lower: expected a list of 3"),
    ({"robot": False, "link_radius_mm": 40}, r"map\.keep_out\.link_radius_mm: applies to the robot's keep-out"),
])
def test_study_file_keep_out_errors_name_the_field(keep, match):
    with pytest.raises(KinrelError, match=match):
        parse_study(_raw_with_keep_out(keep), source=str(DEMO))


def test_study_file_keep_out_values_in_si():
    study = parse_study(_raw_with_keep_out({"column_radius_mm": 200, "column_top_mm": 150, "link_radius_mm": 40,
                                            "floor_mm": -330, "boxes": [{"name": "feeder", "lower_mm": [400, -100, -330],
                                                                         "upper_mm": [600, 100, 50]}]}),
                        source=str(DEMO))
    k = parse_keep_out(study.raw["map"]["keep_out"], study.model)
    assert (k.column_radius, k.column_top, k.link_radius, k.floor) == pytest.approx((0.2, 0.15, 0.04, -0.33))
    (b,) = k.boxes
    assert b.name == "feeder" and b.lower == pytest.approx((0.4, -0.1, -0.33)) and b.upper == pytest.approx((0.6, 0.1, 0.05))
    off = parse_keep_out({"robot": False}, study.model)
    assert off.column_axis is None and off.link_radius is None and off.floor is None


def test_demo_workspace_map_best_cell_is_outside_the_robot_keep_out():
    """The demo's plane map: without a keep-out its best cell sits over the robot's own J1 axis; with it, outside."""
    from kinrel.study.maps import map_keep_out, study_map
    from kinrel.workspace.keepout import KeepOut as K

    study = load_study(DEMO)
    model = study.model
    radius = abs(model.a[0]) + 0.1  # the documented column: |a_1| + 100 mm about the J1 axis (World z through 0)
    bare = study_map(study, kind="plane", size=[31, 31], keep_out=K())
    p_bare = np.array(bare.best()["position"])
    assert np.hypot(p_bare[0], p_bare[1]) < radius  # the artefact the keep-out removes
    m = study_map(study, kind="plane", size=[31, 31])
    keep = map_keep_out(study)
    assert m.excluded is not None and m.excluded.sum() > 0 and not (m.excluded & m.reachable).any()
    best = m.best()
    p = np.array(best["position"])
    assert np.hypot(p[0], p[1]) >= radius
    # its configuration: no DH frame below the floor, none from the elbow on inside the column, not in the box
    frames = [T[:3, 3] for T in _dh_frames(model, np.array(best["q"]))]
    assert all(f[2] >= keep.floor for f in frames)
    assert all(not (np.hypot(f[0], f[1]) < radius and f[2] <= keep.column_top) for f in frames[1:])
    (box,) = keep.boxes
    assert not np.all((p >= box.lower) & (p <= box.upper))
    # every excluded cell was reachable without the keep-out
    assert np.all(bare.reachable[m.excluded])


def test_column_top_below_the_floor_is_refused():
    study = load_study(DEMO)
    with pytest.raises(KinrelError, match=r"map\.keep_out\.column_top_mm: expected above the floor"):
        parse_study(_raw_with_keep_out({"floor_mm": 200}), source=str(DEMO))
    assert robot_keep_out(study.model, column=False, floor=0.2).column_axis is None


def test_excluded_cells_reach_the_csv_and_npz(tmp_path):
    import pandas as pd

    from kinrel.study.maps import study_map
    from kinrel.workspace import ReliabilityMap

    m = study_map(load_study(DEMO), kind="plane", size=[9, 9])
    m.to_csv(tmp_path / "m.csv")
    df = pd.read_csv(tmp_path / "m.csv", comment="#")
    np.testing.assert_array_equal(df["keep_out"].to_numpy().reshape(9, 9), m.excluded.astype(int))
    assert df["keep_out"].sum() > 0 and not (df["keep_out"] & df["reachable"]).any()
    m.to_npz(tmp_path / "m.npz")
    np.testing.assert_array_equal(ReliabilityMap.from_npz(tmp_path / "m.npz").excluded, m.excluded)


def test_the_documented_keep_out_fragment_parses():
    import re
    import tomllib

    doc = (Path(__file__).resolve().parents[1] / "docs" / "study-files.md").read_text(encoding="utf-8")
    (block,) = re.findall(r"```text\n(\[map\.keep_out\].*?)```", doc, flags=re.S)
    keep = tomllib.loads(block)["map"]["keep_out"]
    study = parse_study(_raw_with_keep_out(keep), source=str(DEMO))
    k = parse_keep_out(study.raw["map"]["keep_out"], study.model)
    assert k.floor == pytest.approx(-0.33) and [b.name for b in k.boxes] == ["feeder"]
    assert k.column_radius == pytest.approx(0.15) and k.link_radius == pytest.approx(0.05)
