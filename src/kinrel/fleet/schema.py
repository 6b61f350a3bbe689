"""The fleet database's tables (SQLAlchemy Core), at the newest schema version.

The migrations in :mod:`kinrel.fleet.migrations` build exactly these tables; the test
suite compares the two (``tests/test_fleet_store.py``). Times are ISO 8601 text (UTC
dates or date-times), operating hours floats, lengths millimetres (the unit of the
files the rows come from).

Tables
------
robots
    One row a robot: ``serial`` (unique), ``model`` (catalogue name, URDF path or the study's
    robot), ``model_kind`` ("catalogue", "urdf", "study"), ``cell``, ``commissioned`` (date),
    the study file (path and text) that gives its error model, targets and tolerance.
targets
    The robot's targets (name, joint configuration in rad as JSON), from its study.
imports
    One row a file imported: kind, SHA-256 of its bytes (unique per kind: the same file twice
    adds nothing), name, rows added.
checks
    Accuracy checks: ``time``, operating ``hours`` (unique per robot), the scalar
    ``measure`` the degradation fit uses (mm², see :mod:`kinrel.fleet.store`), its kind, and
    what the check reported (σ per axis, RP, AP in mm).
failures
    Failure events: hours, date, component, accuracy-related.
calibrations
    Calibrations: hours, date, reset mode and γ (what was reset), a note.
"""
from __future__ import annotations

from sqlalchemy import (
    Boolean,
    Column,
    Float,
    ForeignKey,
    Index,
    Integer,
    MetaData,
    String,
    Table,
    Text,
    UniqueConstraint,
)

__all__ = ["metadata", "robots", "targets", "imports", "checks", "failures", "calibrations", "SCHEMA_HEAD"]

#: The newest migration's revision id (kinrel.fleet.migrations.versions).
SCHEMA_HEAD = "0001"

metadata = MetaData()

robots = Table(
    "robots", metadata,
    Column("id", Integer, primary_key=True, autoincrement=True),
    Column("serial", String(120), nullable=False, unique=True),
    Column("model", String(500), nullable=False),
    Column("model_kind", String(20), nullable=False),
    Column("cell", String(200), nullable=False, server_default=""),
    Column("commissioned", String(10), nullable=False),
    Column("study_path", String(1000), nullable=True),
    Column("study_toml", Text, nullable=True),
    Column("created", String(32), nullable=False),
)

targets = Table(
    "targets", metadata,
    Column("id", Integer, primary_key=True, autoincrement=True),
    Column("robot_id", Integer, ForeignKey("robots.id", ondelete="CASCADE"), nullable=False, index=True),
    Column("name", String(200), nullable=False),
    Column("q_rad", Text, nullable=False),
    UniqueConstraint("robot_id", "name", name="uq_targets_robot_name"),
)

imports = Table(
    "imports", metadata,
    Column("id", Integer, primary_key=True, autoincrement=True),
    Column("kind", String(20), nullable=False),
    Column("sha256", String(64), nullable=False),
    Column("filename", String(1000), nullable=False),
    Column("rows", Integer, nullable=False),
    Column("imported", String(32), nullable=False),
    UniqueConstraint("kind", "sha256", name="uq_imports_kind_sha256"),
)

checks = Table(
    "checks", metadata,
    Column("id", Integer, primary_key=True, autoincrement=True),
    Column("robot_id", Integer, ForeignKey("robots.id", ondelete="CASCADE"), nullable=False, index=True),
    Column("time", String(32), nullable=False),
    Column("hours", Float, nullable=False),
    Column("measure", Float, nullable=False),
    Column("measure_kind", String(20), nullable=False),
    Column("sigma_x_mm", Float, nullable=True),
    Column("sigma_y_mm", Float, nullable=True),
    Column("sigma_z_mm", Float, nullable=True),
    Column("rp_mm", Float, nullable=True),
    Column("ap_mm", Float, nullable=True),
    Column("import_id", Integer, ForeignKey("imports.id"), nullable=True),
    UniqueConstraint("robot_id", "hours", name="uq_checks_robot_hours"),
    Index("ix_checks_robot_time", "robot_id", "time"),
)

failures = Table(
    "failures", metadata,
    Column("id", Integer, primary_key=True, autoincrement=True),
    Column("robot_id", Integer, ForeignKey("robots.id", ondelete="CASCADE"), nullable=False, index=True),
    Column("hours", Float, nullable=False),
    Column("date", String(32), nullable=False),
    Column("component", String(300), nullable=False, server_default=""),
    Column("accuracy", Boolean, nullable=False),
    Column("import_id", Integer, ForeignKey("imports.id"), nullable=True),
    UniqueConstraint("robot_id", "hours", "component", name="uq_failures_robot_hours_component"),
)

calibrations = Table(
    "calibrations", metadata,
    Column("id", Integer, primary_key=True, autoincrement=True),
    Column("robot_id", Integer, ForeignKey("robots.id", ondelete="CASCADE"), nullable=False, index=True),
    Column("hours", Float, nullable=False),
    Column("date", String(32), nullable=False),
    Column("reset", String(20), nullable=False),
    Column("gamma", Float, nullable=True),
    Column("note", String(500), nullable=False, server_default=""),
    UniqueConstraint("robot_id", "hours", name="uq_calibrations_robot_hours"),
)
