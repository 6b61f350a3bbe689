"""FK and Jacobians against independent formulations (PoE, explicit DH products, finite differences)."""
import numpy as np
import pytest
from scipy.linalg import expm

from kinrel import KinrelError
from kinrel.geometry.kinematics import condition_number, fk, jacobian, manipulability, parameter_jacobian, singularity_distances
from kinrel.geometry.model import RobotModel
from kinrel.geometry.robots import get_robot, robot_names
from kinrel.geometry.rotations import make_transform, matrix_to_rotvec, rotx, roty, rotz

# --- independent references -------------------------------------------------------------

# REFERENCE.md: joint origins (parent frame, base_link), axes; World = base_link + 0.330 z.
FANUC_AXES = np.array([[0, 0, 1], [0, 1, 0], [0, -1, 0], [-1, 0, 0], [0, -1, 0], [-1, 0, 0]], float)


def fanuc_origins(L2, L4):
    return np.array([[0, 0, 0.330], [0.050, 0, 0], [0, 0, L2], [0, 0, 0.035], [L4, 0, 0], [0.080, 0, 0]], float)


def twist_hat(w, v):
    S = np.zeros((4, 4))
    S[:3, :3] = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
    S[:3, 3] = v
    return S


def fanuc_poe(L2, L4, q_mech):
    """Space-frame product of exponentials from the maker's joint origins and axes."""
    origins = fanuc_origins(L2, L4)
    points = np.cumsum(origins, axis=0)  # all joint rotations are identity at zero
    M = np.eye(4)
    # tool0 = flange rotated rpy(pi, -pi/2, 0) -> Rz(0) Ry(-pi/2) Rx(pi)
    M[:3, :3] = roty(-np.pi / 2) @ rotx(np.pi)
    M[:3, 3] = points[-1]
    T = np.eye(4)
    for w, pnt, th in zip(FANUC_AXES, points, q_mech):
        T = T @ expm(twist_hat(w, -np.cross(w, pnt)) * th)
    T = T @ M
    T[2, 3] -= 0.330  # base_link -> FANUC World
    return T


def dh_matrix(theta, d, a, alpha):
    ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
    return np.array([[ct, -st * ca, st * sa, a * ct], [st, ct * ca, -ct * sa, a * st], [0, sa, ca, d], [0, 0, 0, 1]])


def dh_fk(model, q_mech):
    T = model.base.copy()
    for i in range(model.n):
        A = dh_matrix(q_mech[i] + model.offset[i], model.d[i], model.a[i], model.alpha[i])
        T = T @ A @ make_transform(roty(model.beta[i]))
    return T @ model.tool


def frame_rpr():
    """A general-frame arm with named joints, a prismatic joint on a tilted axis and a -y axis."""
    origins = [make_transform(None, [0, 0, 0.3]), make_transform(rotz(0.1) @ roty(-0.2) @ rotx(0.3), [0.1, 0, 0.05]),
               make_transform(roty(1.5707963), [0, 0.05, 0.2])]
    return RobotModel("rpr", "frame", origins=origins, axes=[[0, 0, 1], [0.6, 0, 0.8], [0, -1, 0]],
                      joint_names=("j1", "slide", "j3"), joint_types=("revolute", "prismatic", "revolute"),
                      limits=[[-3, 3], [-0.1, 0.4], [-3, 3]])


def model_named(name):
    return frame_rpr() if name == "frame_rpr" else get_robot(name)


def random_q(model, rng, n):
    qm = rng.uniform(model.limits[:, 0], model.limits[:, 1], size=(n, model.n))
    return model.from_mechanical(qm), qm


# --- tests -----------------------------------------------------------------------------------

@pytest.mark.parametrize("name,L2,L4,p0", [("fanuc_lrmate200id7l", 0.440, 0.420, (0.550, 0, 0.475)),
                                           ("fanuc_lrmate200id", 0.330, 0.335, (0.465, 0, 0.365))])
@pytest.mark.slow
def test_fanuc_fk_matches_product_of_exponentials(name, L2, L4, p0):
    m = get_robot(name)
    T0 = fk(m, np.zeros(6))
    np.testing.assert_allclose(T0[:3, 3], p0, atol=1e-15)
    np.testing.assert_allclose(T0[:3, 2], [1, 0, 0], atol=1e-15)  # tool z along +x of World
    rng = np.random.default_rng(0)
    q, qm = random_q(m, rng, 2000)
    T = fk(m, q)
    ref = np.array([fanuc_poe(L2, L4, x) for x in qm])
    np.testing.assert_allclose(T, ref, atol=1e-12)


def test_fanuc_controller_convention():
    m = get_robot("fanuc_lrmate200id7l")
    mm = m.with_joint_convention("mechanical")
    q = np.radians([10, 30, -20, 40, -50, 60])
    qm = q.copy()
    qm[2] = q[2] + q[1]
    np.testing.assert_allclose(fk(m, q), fk(mm, qm), atol=1e-15)
    # moving J2 alone in the controller convention keeps the forearm's angle to the horizontal
    a = fk(m, np.radians([0, 0, 0, 0, 0, 0]))
    b = fk(m, np.radians([0, 30, 0, 0, 0, 0]))
    np.testing.assert_allclose(a[:3, :3], b[:3, :3], atol=1e-12)


def test_general_frame_convention_matches_dh():
    """The FANUC 7L written with URDF-style frames (origins + axes) equals its DH model."""
    m = get_robot("fanuc_lrmate200id7l")
    o = fanuc_origins(0.440, 0.420)
    o[0, 2] = 0.0  # World frame
    origins = np.array([make_transform(None, x) for x in o])
    tool = make_transform(roty(-np.pi / 2) @ rotx(np.pi))
    fr = RobotModel("fanuc_frames", "frame", origins=origins, axes=FANUC_AXES, tool=tool, limits=m.limits)
    rng = np.random.default_rng(1)
    q, qm = random_q(m, rng, 1000)
    np.testing.assert_allclose(fk(fr, qm), fk(m, q), atol=1e-12)


@pytest.mark.parametrize("name", ["puma560", "ur5e", "paper_table2", "planar_2r"])
def test_dh_robots_match_explicit_dh_product_and_poe(name):
    m = get_robot(name)
    rng = np.random.default_rng(2)
    q, qm = random_q(m, rng, 1000)
    T = fk(m, q)
    ref = np.array([dh_fk(m, x) for x in qm])
    np.testing.assert_allclose(T, ref, atol=1e-12)
    # product of exponentials built from the zero-configuration frames
    frames, Tz = [], np.eye(4)
    for i in range(m.n):
        frames.append(Tz.copy())
        Tz = Tz @ dh_matrix(m.offset[i], m.d[i], m.a[i], m.alpha[i])
    M = Tz
    poe = []
    for x in qm[:200]:
        P = np.eye(4)
        for Fi, th in zip(frames, x):
            w, pnt = Fi[:3, 2], Fi[:3, 3]
            P = P @ expm(twist_hat(w, -np.cross(w, pnt)) * th)
        poe.append(P @ M)
    np.testing.assert_allclose(T[:200], np.array(poe), atol=1e-12)


def test_mdh_convention_against_explicit_craig_product():
    a = [0, 0, 0.4318, 0.0203, 0, 0]
    d = [0, 0, 0.15005, 0.4318, 0, 0]
    al = [0, -np.pi / 2, 0, -np.pi / 2, np.pi / 2, -np.pi / 2]
    m = RobotModel("puma_mdh", "mdh", a=a, d=d, alpha=al, beta=[0, 0, 0.01, 0, 0, 0])
    rng = np.random.default_rng(3)
    q = rng.uniform(-3, 3, (200, 6))
    ref = []
    for x in q:
        T = np.eye(4)
        for i in range(6):
            T = T @ make_transform(rotx(al[i])) @ make_transform(None, [a[i], 0, 0]) @ make_transform(roty(m.beta[i]))
            T = T @ make_transform(rotz(x[i])) @ make_transform(None, [0, 0, d[i]])
        ref.append(T)
    np.testing.assert_allclose(fk(m, q), np.array(ref), atol=1e-12)


def test_batch_shapes_are_kept():
    m = get_robot("planar_2r")
    assert fk(m, np.zeros(2)).shape == (4, 4)
    assert fk(m, np.zeros((1, 2))).shape == (1, 4, 4)
    assert fk(m, np.zeros((3, 5, 2))).shape == (3, 5, 4, 4)
    assert jacobian(m, np.zeros((1, 2))).shape == (1, 6, 2)
    assert parameter_jacobian(m, np.zeros((4, 1, 2))).shape == (4, 1, 6, len(m.parameter_names))


@pytest.mark.parametrize("name", robot_names() + ("frame_rpr",))
def test_geometric_jacobian_matches_finite_differences(name):
    m = model_named(name)
    rng = np.random.default_rng(4)
    q, _ = random_q(m, rng, 20)
    q = m.from_mechanical(np.clip(m.to_mechanical(q), m.limits[:, 0] + 1e-3, m.limits[:, 1] - 1e-3))
    J = jacobian(m, q)
    h = 1e-6
    for j in range(m.n):
        dq = np.zeros(m.n)
        dq[j] = h
        Tp, Tm = fk(m, q + dq, limits="ignore"), fk(m, q - dq, limits="ignore")
        dp = (Tp[:, :3, 3] - Tm[:, :3, 3]) / (2 * h)
        dw = matrix_to_rotvec(Tp[:, :3, :3] @ np.swapaxes(Tm[:, :3, :3], -1, -2)) / (2 * h)
        np.testing.assert_allclose(J[:, :3, j], dp, atol=1e-8)
        np.testing.assert_allclose(J[:, 3:, j], dw, atol=1e-8)


@pytest.mark.parametrize("name", ["fanuc_lrmate200id7l", "planar_2r", "ur5e", "frame_rpr"])
@pytest.mark.parametrize("frame", ["tool", "world"])
def test_parameter_jacobian_matches_finite_differences(name, frame):
    m = model_named(name)
    # non-trivial base and tool so that their columns are exercised
    m = m.with_base(make_transform(rotz(0.3) @ rotx(0.2), [0.1, -0.2, 0.05])).with_tool(
        m.tool @ make_transform(roty(0.4), [0.01, 0.02, 0.15]))
    rng = np.random.default_rng(5)
    q = m.from_mechanical(rng.uniform(m.limits[:, 0] * 0.9, m.limits[:, 1] * 0.9, size=(3, m.n)))
    Jp = parameter_jacobian(m, q, frame=frame)
    T0 = fk(m, q, limits="ignore")
    h = 1e-6
    for k, pname in enumerate(m.parameter_names):
        Tp = fk(m.with_parameters({pname: h}), q, limits="ignore")
        Tm = fk(m.with_parameters({pname: -h}), q, limits="ignore")
        dp = (Tp[:, :3, 3] - Tm[:, :3, 3]) / (2 * h)
        if frame == "tool":
            dp = np.einsum("nji,nj->ni", T0[:, :3, :3], dp)
            dw = matrix_to_rotvec(np.swapaxes(Tm[:, :3, :3], -1, -2) @ Tp[:, :3, :3]) / (2 * h)
        else:
            dw = matrix_to_rotvec(Tp[:, :3, :3] @ np.swapaxes(Tm[:, :3, :3], -1, -2)) / (2 * h)
        np.testing.assert_allclose(Jp[:, :3, k], dp, atol=2e-8, err_msg=pname)
        np.testing.assert_allclose(Jp[:, 3:, k], dw, atol=2e-8, err_msg=pname)


def test_hayati_beta_represents_parallel_axis_misalignment_continuously():
    m = get_robot("fanuc_lrmate200id7l")
    q = m.configuration("medium")
    T0 = fk(m, q)
    dev = [np.linalg.norm(fk(m.with_parameters({"beta_2": b}), q)[:3, 3] - T0[:3, 3]) for b in (1e-6, 1e-5, 1e-4)]
    ratios = np.array(dev[1:]) / np.array(dev[:-1])
    np.testing.assert_allclose(ratios, 10, rtol=1e-3)  # linear in beta: no jump at beta = 0
    Jp = parameter_jacobian(m, q)
    assert np.linalg.norm(Jp[:, m.parameter_index["beta_2"]]) > 0.1


def test_dexterity_measures():
    m = get_robot("planar_2r")
    # planar 2R: det of the position Jacobian = l1 l2 sin(q2)
    for q2 in (0.3, 1.0, 2.0):
        w = manipulability(m, [0.4, q2], part="position")
        assert w == pytest.approx(0.35 * 0.25 * abs(np.sin(q2)), rel=1e-12)
    f = get_robot("fanuc_lrmate200id7l")
    s = singularity_distances(f, np.radians([0, 0, 0, 0, 0, 0]))
    assert s.wrist == pytest.approx(0, abs=1e-12)
    assert np.isinf(condition_number(f, np.zeros(6)))
    s = singularity_distances(f, f.configuration("compact"))
    assert s.wrist == pytest.approx(np.radians(60))  # compact has J5 = -60 deg
    assert s.elbow > 0.1 and s.sigma_min > 0


def test_model_validation_errors():
    with pytest.raises(KinrelError, match="convention"):
        RobotModel("x", "bogus", a=[0], d=[0], alpha=[0])
    with pytest.raises(KinrelError, match="tool"):
        RobotModel("x", "dh", a=[1], d=[0], alpha=[0], tool=np.diag([2.0, 1, 1, 1]))
    with pytest.raises(KinrelError, match="d: expected 2"):
        RobotModel("x", "dh", a=[1, 1], d=[0], alpha=[0, 0])
    with pytest.raises(KinrelError, match="axes"):
        RobotModel("x", "frame", origins=np.eye(4)[None], axes=[[0, 0, 2.0]])
    with pytest.raises(KinrelError, match="limits"):
        RobotModel("x", "dh", a=[1], d=[0], alpha=[0], limits=[[1, -1]])
    with pytest.raises(KinrelError, match="robot: expected one of"):
        get_robot("nope")
    m = get_robot("fanuc_lrmate200id7l")
    with pytest.raises(KinrelError, match="trailing shape"):
        fk(m, np.zeros(5))
    with pytest.raises(KinrelError, match="finite"):
        fk(m, [0, 0, np.nan, 0, 0, 0])
    with pytest.raises(KinrelError, match="outside its limits"):
        fk(m, np.radians([0, 0, 0, 0, 130, 0]))
    with pytest.warns(UserWarning, match="outside its limits"):
        fk(m, np.radians([0, 0, 0, 0, 130, 0]), limits="warn")
    with pytest.raises(KinrelError, match="unknown name"):
        m.with_parameters({"a_9": 1.0})


def test_models_pickle_for_distributed_workers():
    import pickle
    m = get_robot("fanuc_lrmate200id7l").with_tool(make_transform(None, [0, 0, 0.1]))
    m2 = pickle.loads(pickle.dumps(m))
    q = m.configuration("extended")
    np.testing.assert_array_equal(fk(m2, q), fk(m, q))
    assert dict(m2.configurations).keys() == dict(m.configurations).keys()


# --- serial / parallel kernels and the checked entry points ------------------------------------

def test_small_batches_take_the_serial_kernels(monkeypatch):
    """Below SERIAL_BELOW poses no parallel region starts; at SERIAL_BELOW the parallel kernel runs."""
    from kinrel.geometry import kinematics

    def refuse(*args):
        raise AssertionError("parallel kernel called")

    monkeypatch.setattr(kinematics, "_fk_parallel", refuse)
    monkeypatch.setattr(kinematics, "_jac_parallel", refuse)
    m = get_robot("fanuc_lrmate200id7l")
    q = m.configuration("medium")
    fk(m, q)
    jacobian(m, q)
    parameter_jacobian(m, np.broadcast_to(q, (kinematics.SERIAL_BELOW - 1, 6)))
    singularity_distances(m, q)
    with pytest.raises(AssertionError, match="parallel kernel called"):
        fk(m, np.broadcast_to(q, (kinematics.SERIAL_BELOW, 6)))
    with pytest.raises(AssertionError, match="parallel kernel called"):
        jacobian(m, np.broadcast_to(q, (kinematics.SERIAL_BELOW, 6)))


@pytest.mark.parametrize("name", ["fanuc_lrmate200id7l", "ur5e"])
def test_serial_and_parallel_kernels_agree_bitwise(name):
    from kinrel.geometry import kinematics as k

    m = get_robot(name)
    _, qm = random_q(m, np.random.default_rng(8), 1300)  # several FK work items, one partial
    fa = k._fk_args(m.chain())
    ci, cv = k._identity_rows(m.n)
    N = qm.shape[0]
    outs = []
    for kernel in (k._fk_poses, lambda *a: k._fk_block(0, N, *a), k._fk_parallel):  # pose by pose, lane groups, threads
        out = np.empty((N, 4, 4))
        assert kernel(*fa, qm, ci, cv, m.limits, 0, out)
        outs.append(out)
    np.testing.assert_array_equal(outs[0], outs[1])
    np.testing.assert_array_equal(outs[0], outs[2])
    np.testing.assert_array_equal(np.array([k.fk_checked(m, x) for x in qm[:70]]), outs[0][:70])  # one pose a call
    ja = k._jac_args(m._chain_full)
    P = len(m.parameter_names)
    for tool_frame in (False, True):
        jac = []
        for kernel in (lambda *a: k._jac_block(0, N, *a), k._jac_parallel):  # serial, threads
            for with_poses in (False, True):
                Jq, Jp, T = np.zeros((N, 6, m.n)), np.zeros((N, 6, P)), np.full((N if with_poses else 0, 4, 4), np.nan)
                assert kernel(*ja, qm, ci, cv, m.limits, 0, m.coupling, tool_frame, Jq, Jp, T)
                jac.append((Jq, Jp, T))
        for other in jac[1:]:  # with or without the poses, serial or threads: the same Jacobians
            np.testing.assert_array_equal(jac[0][0], other[0])
            np.testing.assert_array_equal(jac[0][1], other[1])
        np.testing.assert_array_equal(jac[1][2], jac[3][2])  # the poses, serial and threads
        # the Jacobian kernel's poses (every parameter an elementary transform) are the FK's to rounding
        np.testing.assert_allclose(jac[1][2], outs[0], rtol=0, atol=1e-14)


def test_checked_entry_points_equal_the_public_functions():
    from kinrel.geometry.kinematics import fk_checked, jacobians_checked, poses_jacobians_checked

    m = get_robot("fanuc_lrmate200id7l")
    q, qm = random_q(m, np.random.default_rng(9), 7)
    qmc = m.to_mechanical(q)
    np.testing.assert_array_equal(fk_checked(m, qmc), fk(m, q))
    np.testing.assert_array_equal(fk_checked(m, qmc.reshape(7, 1, 6)), fk(m, q.reshape(7, 1, 6)))
    Jq, Jp = jacobians_checked(m, qmc, tool_frame=True)
    np.testing.assert_array_equal(Jq, jacobian(m, q, frame="tool"))
    np.testing.assert_array_equal(Jp, parameter_jacobian(m, q, frame="tool"))
    for shape in ((7, 6), (7, 1, 6), (6,)):  # both at once: the Jacobians bit for bit, the poses to rounding
        qs = qmc.reshape(shape) if shape != (6,) else qmc[0]
        T, Jq2, Jp2 = poses_jacobians_checked(m, qs, tool_frame=True)
        Jq1, Jp1 = jacobians_checked(m, qs, tool_frame=True)
        np.testing.assert_array_equal(Jq2, Jq1)
        np.testing.assert_array_equal(Jp2, Jp1)
        assert T.shape == shape[:-1] + (4, 4)
        np.testing.assert_allclose(T, fk_checked(m, qs), rtol=0, atol=1e-14)
    # the user-convention Jacobian follows the coupling (J3_mech = J3 + J2): chain rule on the mechanical one
    Jmech = jacobian(m.with_joint_convention("mechanical"), qmc)
    np.testing.assert_allclose(jacobian(m, q), Jmech @ m.coupling, atol=1e-15)


def test_public_functions_validate_joints_once(monkeypatch):
    """check_joints, or for a small batch the kernel that validates as it computes, runs once per call."""
    from kinrel.geometry import kinematics
    from kinrel.geometry.inverse import ik, ik_numerical
    from kinrel.uncertainty import ErrorModel, propagate

    calls = []
    check = RobotModel.check_joints

    def counting(self, q, **kw):
        calls.append(kw.get("name", "q"))
        return check(self, q, **kw)

    monkeypatch.setattr(RobotModel, "check_joints", counting)
    for name, at in (("_fk_poses", -2), ("_jac_block", -6)):  # at: the kernels' check (_jac_block: the serial kernel)
        def validating(*args, _kernel=getattr(kinematics, name), _name=name, _at=at):
            ok = _kernel(*args)
            if ok and args[_at] > 0:  # a refused batch goes on to check_joints; 0: mechanical angles, unchecked
                calls.append(_name)
            return ok

        monkeypatch.setattr(kinematics, name, validating)
    m = get_robot("fanuc_lrmate200id7l")
    q = m.configuration("medium")
    T = fk(m, q)
    em = ErrorModel.from_spec(m, groups={"encoder": 1e-4})
    for f, n in [(lambda: fk(m, q), 1), (lambda: jacobian(m, q), 1), (lambda: parameter_jacobian(m, q), 1),
                 (lambda: singularity_distances(m, q), 1), (lambda: condition_number(m, q), 1),
                 (lambda: manipulability(m, q), 1), (lambda: propagate(em, q), 1), (lambda: ik(m, T), 0),
                 (lambda: ik(m, T, q0=q), 1), (lambda: ik_numerical(m, T, q0=q), 1)]:
        calls.clear()
        f()
        assert len(calls) == n, calls


@pytest.mark.parametrize("name", ["fanuc_lrmate200id7l", "ur5e", "coupled"])
def test_validating_kernels_as_the_general_path(name):
    """The kernels that validate as they compute (one compiled call, any batch size) accept, warn
    and refuse exactly what check_joints does, and compute what the general path (check_joints,
    to_mechanical, the kernels on mechanical angles) computes, bit for bit; also for a coupling
    the kernels do not apply themselves ("coupled": q @ coupling.T first)."""
    import warnings

    from kinrel import KinrelWarning
    from kinrel.geometry import kinematics

    if name == "coupled":
        m0 = get_robot("fanuc_lrmate200id7l")
        C = np.eye(6)
        C[2, 1], C[5, 3], C[5, 4] = 0.5, 1.0, -1.0  # a coefficient not +-1, a row of three
        m = RobotModel("coupled", "dh", a=m0.a, d=m0.d, alpha=m0.alpha, offset=m0.offset, limits=m0.limits, coupling=C)
        assert kinematics._plan(m).rows is None
    else:
        m = get_robot(name)
        assert kinematics._plan(m).rows is not None
    q, _ = random_q(m, np.random.default_rng(11), 5)
    for N in (1, kinematics.SERIAL_BELOW - 1, kinematics.SERIAL_BELOW):
        qs = np.broadcast_to(q[0], (N, 6)) if N > 1 else q[0]
        qm = kinematics._mechanical(m, qs, "raise")
        np.testing.assert_array_equal(fk(m, qs), kinematics.fk_checked(m, qm))
        Jq, Jp = kinematics.jacobians_checked(m, qm, tool_frame=False)
        np.testing.assert_array_equal(jacobian(m, qs), Jq)
        np.testing.assert_array_equal(parameter_jacobian(m, qs, frame="world"), Jp)
    for f in (fk, jacobian, parameter_jacobian):
        np.testing.assert_array_equal(f(m, q), np.array([f(m, x) for x in q]))
    if name != "fanuc_lrmate200id7l":
        return
    big = np.broadcast_to(q[0], (kinematics.SERIAL_BELOW, 6))
    outside = q[0].copy()
    outside[0] = m.limits[0, 1] + 0.1  # J1 mechanical = J1 user
    with pytest.raises(KinrelError, match="J1"):
        fk(m, outside)
    with pytest.warns(KinrelWarning, match="J1"):
        T = fk(m, outside, limits="warn")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        np.testing.assert_array_equal(fk(m, outside, limits="ignore"), T)
        np.testing.assert_array_equal(jacobian(m, outside), jacobian(m, np.broadcast_to(outside, big.shape))[0])
    for bad in (np.array([0, 0, np.nan, 0, 0, 0]), [0, 0, np.inf, 0, 0, 0]):
        for f in (fk, jacobian):
            with pytest.raises(KinrelError, match="finite"):
                f(m, bad)
    with pytest.raises(KinrelError, match="trailing shape"):
        fk(m, np.zeros(5))
    with pytest.raises(KinrelError, match="limits"):
        fk(m, q[0], limits="loose")
    with pytest.raises(KinrelError, match="frame"):
        jacobian(m, q[0], frame="base")
