"""``kinrel fk ROBOT J1 ... Jn``: forward kinematics."""
from __future__ import annotations

import warnings

import numpy as np

from kinrel._core.validation import KinrelError
from kinrel.cli._common import add_robot_argument, dump_json, get_model, joint_factors, read_numeric_csv


def register(sub) -> None:
    p = sub.add_parser(
        "fk",
        help="forward kinematics",
        description="Tool pose of a catalogue robot, a study file's robot (with its tool and base) or a URDF chain. "
        "JSON is SI: metres, radians (W,P,R = fixed X-Y-Z angles).",
    )
    add_robot_argument(p)
    p.add_argument("joints", nargs="*", type=float, metavar="J",
                   help="joint values (rad, or deg with --deg; prismatic joints m, or mm with --deg)")
    p.add_argument("--csv", metavar="FILE", help="one configuration per row ('-' reads stdin)")
    p.add_argument("--deg", action="store_true",
                   help="joint angles in degrees and prismatic joints in mm (plain output in mm/deg)")
    p.add_argument("--mechanical", action="store_true", help="mechanical joint convention instead of the maker's")
    p.add_argument("--allow-out-of-limits", action="store_true", help="warn instead of failing outside the joint limits")
    p.add_argument("--json", action="store_true", help="machine-readable output (SI)")
    # one configuration: a few kernel calls, which run as Python (kinrel.cli._few_poses)
    p.set_defaults(func=run, few_poses=lambda a: a.csv is None)


def run(args) -> int:
    from kinrel.geometry.kinematics import fk
    from kinrel.geometry.rotations import matrix_to_wpr

    model = get_model(args)
    if args.csv is not None:
        if args.joints:
            raise KinrelError("joints: give joint angles or --csv FILE, not both")
        q = read_numeric_csv(args.csv, "--csv", model.n)
    else:
        if len(args.joints) != model.n:
            what = "values" if model.prismatic.any() else "angles"
            raise KinrelError(f"joints: {model.name} expects {model.n} joint {what} "
                              f"({', '.join(model.joint_labels)}), got {len(args.joints)}")
        q = np.array([args.joints])
    q = q * joint_factors(model, args.deg)
    with warnings.catch_warnings():
        T = fk(model, q, limits="warn" if args.allow_out_of_limits else "raise")
    wpr = matrix_to_wpr(T[..., :3, :3])
    records = [
        {"robot": model.name, "position": T[i, :3, 3].tolist(), "rotation": T[i, :3, :3].tolist(), "wpr": wpr[i].tolist()}
        for i in range(T.shape[0])
    ]
    if args.json:
        dump_json(records if args.csv is not None else records[0])
        return 0
    print(f"{model.name}: faceplate/tool pose in world  (x y z mm, W P R deg)")
    for i in range(T.shape[0]):
        x, y, z = T[i, :3, 3] * 1e3
        w, p, r = np.degrees(wpr[i])
        print(f"  x={x:10.4f}  y={y:10.4f}  z={z:10.4f}   W={w:9.4f}  P={p:9.4f}  R={r:9.4f}")
    return 0
