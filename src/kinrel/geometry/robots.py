"""The catalogue of named robots (``kinrel robots``).

Every entry is a function returning an immutable :class:`~kinrel.geometry.RobotModel`;
:func:`get_robot` looks one up by name and lists the valid names when it does not exist.

Geometry sources
----------------
* FANUC LR Mate 200iD/7L and 200iD: the maker's robot description (ROS-Industrial
  ``fanuc_lrmate200id_support``, with FANUC's own description agreeing); poses are of the
  faceplate (UTOOL 0) in the FANUC World frame (origin on the J1 axis at J2 height); joint
  angles default to the controller convention (J3 measured from the horizontal:
  ``J3_mech = J3 + J2``). Joint limits are the description's, on mechanical angles.
* ``paper_table2``: the DH table exactly as printed in the paper (Tables 2 and 4). It does
  **not** describe the real robot (lengths of the standard 200iD shifted by a row, the
  0.035 m J3-J4 offset missing, J3 parallel to J4); kept as "the model as published".
* ``planar_2r``: the paper's planar prototype, l1 = 0.35 m, l2 = 0.25 m.
* ``puma560``: the standard-DH PUMA 560 of Corke's Robotics Toolbox (Armstrong et al.).
* ``ur5e``: Universal Robots' published DH parameters for the UR5e.
* ``franka_panda``: the modified-DH (Craig) table and joint limits of Franka's documentation
  ("Robot and interface specifications", https://frankaemika.github.io/docs/control_parameters.html);
  the pose is of the flange (``panda_link8``: 0.107 m past joint 7).
* ``xarm7``: UFACTORY's modified-DH table and joint ranges of the xArm7 ("Kinematic and
  Dynamic Parameters of UFACTORY xArm Series", help.ufactory.cc article 4330809, and the
  xArm7 datasheet); the pose is of the flange (``link_eef``).

Both 7-DOF tables agree with the makers' URDFs (example-robot-data ``panda_description``,
``xarm_description``): ``tests/test_redundancy.py`` compares FK with a product of the URDF
joint transforms.
"""
from __future__ import annotations

from typing import Callable

import numpy as np

from kinrel._core.validation import check_choice
from kinrel.geometry.model import RobotModel
from kinrel.geometry.rotations import make_transform, rotx, roty, rotz
from kinrel.geometry.structure import screw_chain

__all__ = ["get_robot", "robot_names", "ROBOTS", "fanuc_urdf_origins"]

_deg = np.radians

# Joint origins (parent frame, m) and axes of the LR Mate 200iD family, from ROS-Industrial fanuc_lrmate200id_support.
_FANUC_AXES = np.array([[0, 0, 1], [0, 1, 0], [0, -1, 0], [-1, 0, 0], [0, -1, 0], [-1, 0, 0]], dtype=float)
# Faceplate (tool0) relative to the J6 flange frame: rpy(pi, -pi/2, 0) = Rz(0) Ry(-pi/2) Rx(pi).
_R_TOOL0 = rotz(0.0) @ roty(-np.pi / 2) @ rotx(np.pi)


def fanuc_urdf_origins(L2: float, L4: float) -> np.ndarray:
    """Joint origins (6, 3) in the parent frame of the 200iD family (J1 on the World origin)."""
    return np.array([[0, 0, 0], [0.050, 0, 0], [0, 0, L2], [0, 0, 0.035], [L4, 0, 0], [0.080, 0, 0]], dtype=float)


def _fanuc(name: str, L2: float, L4: float, j3_max_deg: float, title: str) -> RobotModel:
    """An LR Mate 200iD-family arm of upper-arm length ``L2``, forearm ``L4`` (m) and J3 upper limit (deg)."""
    a = np.array([0.050, L2, 0.035, 0, 0, 0])
    d = np.array([0, 0, 0, -L4, 0, -0.080])
    alpha = np.array([-np.pi / 2, np.pi, -np.pi / 2, np.pi / 2, -np.pi / 2, 0])
    offset = np.array([0, -np.pi / 2, 0, 0, 0, 0])
    limits = _deg(np.array([[-170, 170], [-100, 145], [-70, j3_max_deg], [-190, 190], [-125, 125], [-360, 360]], float))
    # faceplate at zero joints, from the joint origins: position sum of origins, rotation tool0
    p0 = fanuc_urdf_origins(L2, L4).sum(axis=0)
    T_face0 = make_transform(_R_TOOL0, p0)
    # the chain at zero in NumPy (screw_chain), not the compiled FK: a catalogue entry is built
    # without compiling the FK kernels (a second of every first run that never asks for a pose)
    T6_0 = screw_chain(RobotModel("tmp", "dh", a=a, d=d, alpha=alpha, offset=offset)).home
    tool = np.linalg.inv(T6_0) @ T_face0
    tool = np.round(tool, 15)  # exact entries are 0, +-1, 0 m: remove 1e-17 noise
    coupling = np.eye(6)
    coupling[2, 1] = 1.0  # J3_mech = J3_controller + J2
    configs = {
        "zero": np.zeros(6),
        # controller convention (deg): J1 J2 J3 J4 J5 J6
        "home": _deg([0, 0, 0, 0, -90, 0]),
        # tool pointing straight down (J5 = -90 - J3), arm in the x-z plane:
        # compact: elbow folded (45 deg from the folded singularity), wrist 0.28 m out (7L)
        "compact": _deg([0, -20, -30, 0, -60, 0]),
        # medium: elbow 60 deg from stretched, wrist 0.66 m out (7L)
        "medium": _deg([0, 25, 0, 0, -90, 0]),
        # extended: elbow 15 deg from the stretched singularity, wrist 0.77 m out (7L)
        "extended": _deg([0, 50, 20, 0, -110, 0]),
    }
    return RobotModel(
        name=name,
        convention="dh",
        a=a,
        d=d,
        alpha=alpha,
        offset=offset,
        tool=tool,
        limits=limits,
        coupling=coupling,
        joint_convention="controller",
        configurations=configs,
        description=f"{title}; faceplate (UTOOL 0) in the FANUC World frame; "
        "controller joint convention (J3_mech = J3 + J2)",
        ik="fanuc",
    )


def fanuc_lrmate200id7l() -> RobotModel:
    """FANUC LR Mate 200iD/7L: faceplate in World, controller joint convention."""
    return _fanuc("fanuc_lrmate200id7l", 0.440, 0.420, 213, "FANUC LR Mate 200iD/7L (reach 0.911 m)")


def fanuc_lrmate200id() -> RobotModel:
    """FANUC LR Mate 200iD (standard arm)."""
    return _fanuc("fanuc_lrmate200id", 0.330, 0.335, 205, "FANUC LR Mate 200iD (reach 0.717 m)")


def paper_table2() -> RobotModel:
    """The DH table as published in the paper (Tables 2 and 4) — not the real robot."""
    return RobotModel(
        name="paper_table2",
        convention="dh",
        a=[0, 0.05, 0.33, 0, 0, 0],
        d=[0.33, 0, 0, 0.335, 0, 0.08],
        alpha=[np.pi / 2, 0, 0, np.pi / 2, -np.pi / 2, 0],
        offset=np.zeros(6),
        limits=_deg([[-170, 170], [-100, 145], [-70, 213], [-190, 190], [-125, 125], [-360, 360]]),
        configurations={"zero": np.zeros(6)},
        description="The paper's DH table as published (Tables 2 and 4); it does not describe the real "
        "LR Mate 200iD/7L (for that: fanuc_lrmate200id7l, from ROS-Industrial fanuc_lrmate200id_support)",
    )


def planar_2r() -> RobotModel:
    """The paper's planar two-link prototype (l1 = 0.35 m, l2 = 0.25 m)."""
    return RobotModel(
        name="planar_2r",
        convention="dh",
        a=[0.35, 0.25],
        d=[0.0, 0.0],
        alpha=[0.0, 0.0],
        offset=[0.0, 0.0],
        limits=_deg([[-180, 180], [-180, 180]]),
        configurations={"zero": np.zeros(2), "table9": _deg([40, 35])},
        description="Planar two-link prototype of the paper (Table 9): l1 = 0.35 m, l2 = 0.25 m",
    )


def puma560() -> RobotModel:
    """PUMA 560, standard DH (as in Corke's Robotics Toolbox)."""
    return RobotModel(
        name="puma560",
        convention="dh",
        a=[0, 0.4318, 0.0203, 0, 0, 0],
        d=[0, 0, 0.15005, 0.4318, 0, 0],
        alpha=[np.pi / 2, 0, -np.pi / 2, np.pi / 2, -np.pi / 2, 0],
        offset=np.zeros(6),
        limits=_deg([[-160, 160], [-45, 225], [-225, 45], [-110, 170], [-100, 100], [-266, 266]]),
        configurations={
            "qz": np.zeros(6),
            "qr": np.array([0, np.pi / 2, -np.pi / 2, 0, 0, 0]),
            "qs": np.array([0, 0, -np.pi / 2, 0, 0, 0]),
            "qn": np.array([0, np.pi / 4, np.pi, 0, np.pi / 4, 0]),
        },
        description="PUMA 560, standard DH parameters (Corke, Robotics Toolbox)",
    )


def ur5e() -> RobotModel:
    """Universal Robots UR5e, the maker's DH parameters."""
    return RobotModel(
        name="ur5e",
        convention="dh",
        a=[0, -0.425, -0.3922, 0, 0, 0],
        d=[0.1625, 0, 0, 0.1333, 0.0997, 0.0996],
        alpha=[np.pi / 2, 0, 0, np.pi / 2, -np.pi / 2, 0],
        offset=np.zeros(6),
        limits=np.tile(_deg([-360, 360]), (6, 1)),
        configurations={"zero": np.zeros(6), "home": np.array([0, -np.pi / 2, 0, -np.pi / 2, 0, 0])},
        description="Universal Robots UR5e, DH parameters published by Universal Robots",
    )


def franka_panda() -> RobotModel:
    """Franka Emika Panda (7 DOF), Franka's modified-DH table; flange pose."""
    return RobotModel(
        name="franka_panda",
        convention="mdh",
        a=[0, 0, 0, 0.0825, -0.0825, 0, 0.088],
        d=[0.333, 0, 0.316, 0, 0.384, 0, 0],
        alpha=[0, -np.pi / 2, np.pi / 2, np.pi / 2, -np.pi / 2, np.pi / 2, np.pi / 2],
        offset=np.zeros(7),
        tool=make_transform(np.eye(3), [0, 0, 0.107]),
        limits=[[-2.8973, 2.8973], [-1.7628, 1.7628], [-2.8973, 2.8973], [-3.0718, -0.0698], [-2.8973, 2.8973],
                [-0.0175, 3.7525], [-2.8973, 2.8973]],
        configurations={
            # franka_ros / libfranka "ready" pose: tool pointing down in front of the base
            "ready": np.array([0, -np.pi / 4, 0, -3 * np.pi / 4, 0, np.pi / 2, np.pi / 4]),
        },
        description="Franka Emika Panda (7 DOF), modified DH of Franka's documentation; flange (panda_link8) pose",
    )


def xarm7() -> RobotModel:
    """UFACTORY xArm7 (7 DOF), UFACTORY's modified-DH table; flange pose."""
    return RobotModel(
        name="xarm7",
        convention="mdh",
        a=[0, 0, 0, 0.0525, 0.0775, 0, 0.076],
        d=[0.267, 0, 0.293, 0, 0.3425, 0, 0.097],
        alpha=[0, -np.pi / 2, np.pi / 2, np.pi / 2, np.pi / 2, np.pi / 2, -np.pi / 2],
        offset=np.zeros(7),
        limits=_deg([[-360, 360], [-118, 120], [-360, 360], [-11, 225], [-360, 360], [-97, 180], [-360, 360]]),
        configurations={
            "zero": np.zeros(7),
            # elbow bent 90 deg, tool pointing down in front of the base
            "ready": _deg([0, 0, 0, 90, 0, 90, 0]),
        },
        description="UFACTORY xArm7 (7 DOF), modified DH published by UFACTORY; flange (link_eef) pose",
    )


ROBOTS: dict[str, Callable[[], RobotModel]] = {
    "fanuc_lrmate200id7l": fanuc_lrmate200id7l,
    "fanuc_lrmate200id": fanuc_lrmate200id,
    "paper_table2": paper_table2,
    "planar_2r": planar_2r,
    "puma560": puma560,
    "ur5e": ur5e,
    "franka_panda": franka_panda,
    "xarm7": xarm7,
}

_CACHE: dict[str, RobotModel] = {}


def robot_names() -> tuple[str, ...]:
    return tuple(ROBOTS)


def get_robot(name: str) -> RobotModel:
    """The catalogue robot called ``name`` (an unknown name lists the valid ones)."""
    factory = check_choice(name, "robot", ROBOTS)
    if name not in _CACHE:
        _CACHE[name] = factory()
    return _CACHE[name]
