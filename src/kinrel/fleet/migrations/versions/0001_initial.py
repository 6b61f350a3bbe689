"""The first fleet schema: robots, targets, imports, checks, failures, calibrations.

Revision ID: 0001
Revises:
"""
import sqlalchemy as sa
from alembic import op

revision = "0001"
down_revision = None
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.create_table(
        "robots",
        sa.Column("id", sa.Integer, primary_key=True, autoincrement=True),
        sa.Column("serial", sa.String(120), nullable=False, unique=True),
        sa.Column("model", sa.String(500), nullable=False),
        sa.Column("model_kind", sa.String(20), nullable=False),
        sa.Column("cell", sa.String(200), nullable=False, server_default=""),
        sa.Column("commissioned", sa.String(10), nullable=False),
        sa.Column("study_path", sa.String(1000), nullable=True),
        sa.Column("study_toml", sa.Text, nullable=True),
        sa.Column("created", sa.String(32), nullable=False),
    )
    op.create_table(
        "targets",
        sa.Column("id", sa.Integer, primary_key=True, autoincrement=True),
        sa.Column("robot_id", sa.Integer, sa.ForeignKey("robots.id", ondelete="CASCADE"), nullable=False, index=True),
        sa.Column("name", sa.String(200), nullable=False),
        sa.Column("q_rad", sa.Text, nullable=False),
        sa.UniqueConstraint("robot_id", "name", name="uq_targets_robot_name"),
    )
    op.create_table(
        "imports",
        sa.Column("id", sa.Integer, primary_key=True, autoincrement=True),
        sa.Column("kind", sa.String(20), nullable=False),
        sa.Column("sha256", sa.String(64), nullable=False),
        sa.Column("filename", sa.String(1000), nullable=False),
        sa.Column("rows", sa.Integer, nullable=False),
        sa.Column("imported", sa.String(32), nullable=False),
        sa.UniqueConstraint("kind", "sha256", name="uq_imports_kind_sha256"),
    )
    op.create_table(
        "checks",
        sa.Column("id", sa.Integer, primary_key=True, autoincrement=True),
        sa.Column("robot_id", sa.Integer, sa.ForeignKey("robots.id", ondelete="CASCADE"), nullable=False, index=True),
        sa.Column("time", sa.String(32), nullable=False),
        sa.Column("hours", sa.Float, nullable=False),
        sa.Column("measure", sa.Float, nullable=False),
        sa.Column("measure_kind", sa.String(20), nullable=False),
        sa.Column("sigma_x_mm", sa.Float, nullable=True),
        sa.Column("sigma_y_mm", sa.Float, nullable=True),
        sa.Column("sigma_z_mm", sa.Float, nullable=True),
        sa.Column("rp_mm", sa.Float, nullable=True),
        sa.Column("ap_mm", sa.Float, nullable=True),
        sa.Column("import_id", sa.Integer, sa.ForeignKey("imports.id"), nullable=True),
        sa.UniqueConstraint("robot_id", "hours", name="uq_checks_robot_hours"),
    )
    op.create_index("ix_checks_robot_time", "checks", ["robot_id", "time"])
    op.create_table(
        "failures",
        sa.Column("id", sa.Integer, primary_key=True, autoincrement=True),
        sa.Column("robot_id", sa.Integer, sa.ForeignKey("robots.id", ondelete="CASCADE"), nullable=False, index=True),
        sa.Column("hours", sa.Float, nullable=False),
        sa.Column("date", sa.String(32), nullable=False),
        sa.Column("component", sa.String(300), nullable=False, server_default=""),
        sa.Column("accuracy", sa.Boolean, nullable=False),
        sa.Column("import_id", sa.Integer, sa.ForeignKey("imports.id"), nullable=True),
        sa.UniqueConstraint("robot_id", "hours", "component", name="uq_failures_robot_hours_component"),
    )
    op.create_table(
        "calibrations",
        sa.Column("id", sa.Integer, primary_key=True, autoincrement=True),
        sa.Column("robot_id", sa.Integer, sa.ForeignKey("robots.id", ondelete="CASCADE"), nullable=False, index=True),
        sa.Column("hours", sa.Float, nullable=False),
        sa.Column("date", sa.String(32), nullable=False),
        sa.Column("reset", sa.String(20), nullable=False),
        sa.Column("gamma", sa.Float, nullable=True),
        sa.Column("note", sa.String(500), nullable=False, server_default=""),
        sa.UniqueConstraint("robot_id", "hours", name="uq_calibrations_robot_hours"),
    )


def downgrade() -> None:
    for name in ("calibrations", "failures", "checks", "imports", "targets", "robots"):
        op.drop_table(name)
