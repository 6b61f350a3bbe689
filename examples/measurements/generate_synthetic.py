"""Write the SYNTHETIC measurement sets of examples/measurements/ (seeded: the same files every run).

Run from the repository root:  python examples/measurements/generate_synthetic.py

Nothing here was measured. Each file says SYNTHETIC in its name and in its first line, with
the recipe that made it:

* ``tracker_pose1_synthetic.txt`` (``kinrel iso9283 ... --columns reflector,x,y,z``): a laser
  tracker reading three reflectors on a robot tool during 10 returns to one pose, in the
  layout of real tracker exports (``reflector_id, x, y, z`` in mm, tracker frame, no header).
  Per return the tool frame moves by a small random rotation (0.001 deg per axis) and
  translation (0.002 mm per axis); each reading adds 0.001 mm of tracker noise per axis.
* ``fanuc_cell_returns_synthetic.csv`` (``kinrel compare`` / ``kinrel fit-errors`` with
  ``fanuc_cell.toml``): 40 returns to each of the study's six targets, rows interleaved in
  cycle order (P1, P2, ..., P6, P1, ...), World frame, mm. Each return draws the error
  parameters of the study's error model, except theta_2, drawn with 0.05 deg instead of the
  study's 0.03 deg, and evaluates the exact forward kinematics; plus 0.005 mm of isotropic
  tracker noise.
* ``fanuc_calibration_synthetic.csv`` (``kinrel calibrate fanuc_lrmate200id7l ... --deg``):
  30 joint configurations drawn uniformly inside 70 % of the joint limits (controller
  convention, degrees) and the faceplate position they reach on an arm whose true
  geometry differs from the nominal by a_2 = +0.30 mm, d_4 = -0.20 mm, theta_2 = +0.020 deg,
  theta_3 = -0.030 deg; plus 0.02 mm of tracker noise per axis.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from kinrel import fk, get_robot, load_study
from kinrel.geometry.rotations import rotvec_to_matrix

HERE = Path(__file__).resolve().parent
SEED = 9283
DEG = np.pi / 180

#: the simulated arm of fanuc_cell_returns_synthetic.csv: theta_2's sigma (the study assumes 0.03 deg)
TRUE_THETA2_DEG = 0.05
RETURN_NOISE_MM = 0.005
RETURNS = 40

#: the true geometry offsets of fanuc_calibration_synthetic.csv (SI)
CAL_TRUTH = {"a_2": 0.30e-3, "d_4": -0.20e-3, "theta_2": 0.020 * DEG, "theta_3": -0.030 * DEG}
CAL_POSES, CAL_NOISE_MM = 30, 0.02


def _mm(v) -> str:
    return f"{v * 1e3:.6f}"


def tracker_pose1(rng: np.random.Generator) -> str:
    """Three reflectors, 10 returns to one pose, tracker frame (mm, reflector_id, x, y, z)."""
    offsets = np.array([[-40.0, 60.0, 20.0], [55.0, 10.0, -30.0], [-15.0, -70.0, 25.0]]) * 1e-3
    R0 = rotvec_to_matrix(rng.normal(0.0, 1.0, 3))
    p0 = np.array([1850.0, -2620.0, -310.0]) * 1e-3
    lines = ["# SYNTHETIC laser-tracker-style repeatability data (generate_synthetic.py, seed 9283): "
             "reflector_id, x, y, z in mm, tracker frame; 10 returns to one pose"]
    for _ in range(10):
        R = R0 @ rotvec_to_matrix(rng.normal(0.0, 0.001 * DEG, 3))
        p = p0 + rng.normal(0.0, 0.002e-3, 3)
        for k, off in enumerate(offsets, start=1):
            x = p + R @ off + rng.normal(0.0, 0.001e-3, 3)
            lines.append(f"{k}, " + ", ".join(_mm(v) for v in x))
    return "\n".join(lines) + "\n"


def cell_returns(rng: np.random.Generator) -> str:
    """Returns to the six targets of fanuc_cell.toml, World frame, rows in cycle order."""
    study = load_study(HERE / "fanuc_cell.toml")
    em = study.errors
    scale = np.ones(len(em.names))
    scale[em.names.index("theta_2")] = TRUE_THETA2_DEG / np.degrees(em.std[em.names.index("theta_2")])
    lines = [f"# SYNTHETIC tracker returns (generate_synthetic.py, seed {SEED}): the error model of fanuc_cell.toml "
             f"with sigma(theta_2) = {TRUE_THETA2_DEG} deg, {RETURN_NOISE_MM} mm tracker noise; World frame, mm",
             "pose_id,x,y,z"]
    draws = {t.name: em.sample(RETURNS, rng) * scale for t in study.targets}
    for j in range(RETURNS):
        for t in study.targets:
            arm = study.model.with_parameters(dict(zip(em.names, draws[t.name][j])))
            p = fk(arm, t.q)[:3, 3] + rng.normal(0.0, RETURN_NOISE_MM * 1e-3, 3)
            lines.append(f"{t.name}," + ",".join(_mm(v) for v in p))
    return "\n".join(lines) + "\n"


def calibration(rng: np.random.Generator) -> str:
    """Joint angles (deg, controller convention) and measured faceplate positions (mm, World)."""
    nominal = get_robot("fanuc_lrmate200id7l")
    lo, hi = nominal.limits[:, 0], nominal.limits[:, 1]
    q = nominal.from_mechanical(rng.uniform(0.7 * lo, 0.7 * hi, (CAL_POSES, 6)))
    p = fk(nominal.with_parameters(CAL_TRUTH), q)[:, :3, 3] + rng.normal(0.0, CAL_NOISE_MM * 1e-3, (CAL_POSES, 3))
    truth = ", ".join(f"{k} = {v * 1e3:+.2f} mm" if not k.startswith("theta") else f"{k} = {v / DEG:+.3f} deg"
                      for k, v in CAL_TRUTH.items())
    lines = [f"# SYNTHETIC calibration poses (generate_synthetic.py, seed {SEED}): true offsets {truth}; "
             f"{CAL_NOISE_MM} mm tracker noise; joints in deg (controller convention), positions in mm (World)",
             "j1,j2,j3,j4,j5,j6,x,y,z"]
    for qi, pi in zip(q, p):
        lines.append(",".join(f"{v:.6f}" for v in np.degrees(qi)) + "," + ",".join(_mm(v) for v in pi))
    return "\n".join(lines) + "\n"


def main() -> None:
    files = {"tracker_pose1_synthetic.txt": tracker_pose1,
             "fanuc_cell_returns_synthetic.csv": cell_returns,
             "fanuc_calibration_synthetic.csv": calibration}
    for k, (name, make) in enumerate(files.items()):
        text = make(np.random.default_rng([SEED, k]))
        (HERE / name).write_text(text)
        print(f"wrote {HERE / name} ({text.count(chr(10))} lines)")


if __name__ == "__main__":
    main()
