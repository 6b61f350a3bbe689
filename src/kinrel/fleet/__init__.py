"""Fleet monitoring: many robots' accuracy checks and failures in a database, R(t), alerts, a dashboard.

Layers inside, bottom up: :mod:`~kinrel.fleet.schema` (the tables, SQLAlchemy Core) and
:mod:`~kinrel.fleet.migrations` (Alembic revisions run from package data);
:mod:`~kinrel.fleet.store` (connect, create/migrate, transactional idempotent imports) and
:mod:`~kinrel.fleet.records` (reading it back);
:mod:`~kinrel.fleet.intensity` (failure intensity over systems: Nelson's MCF, a test of one
common Crow-AMSAA intensity); :mod:`~kinrel.fleet.compute` (per robot: degradation fit since
the last calibration, R(t) with its band, alerts; the fleet status; forecasts on Dask);
:mod:`~kinrel.fleet.synthetic` (a seeded synthetic fleet); :mod:`~kinrel.fleet.pages` (HTML)
and :mod:`~kinrel.fleet.server` (the FastAPI dashboard and JSON API). See docs/fleet.md.
"""
from kinrel._core.lazy import attach

__getattr__, __dir__, __all__ = attach(__name__, {
    "kinrel.fleet.store": [
        "database_url", "open_db", "init_db", "schema_revision", "add_robot", "import_checks", "import_failures",
        "import_iso9283", "add_calibration", "import_robots", "import_calibrations", "post_check", "post_failure",
        "ImportResult", "integrity_check",
        "UnknownRobot", "Conflict",
    ],
    "kinrel.fleet.records": ["RobotData", "FleetData", "load_fleet"],
    "kinrel.fleet.intensity": ["MeanCumulativeFunction", "mean_cumulative_function", "SharedIntensityTest",
                               "shared_intensity_test"],
    "kinrel.fleet.compute": ["Alert", "TargetStatus", "RobotStatus", "FleetStatus", "robot_status", "fleet_status",
                             "RobotForecast", "fleet_forecast", "robot_forecast"],
    "kinrel.fleet.synthetic": ["SyntheticFleet", "synthetic_fleet", "write_synthetic_fleet", "load_synthetic_fleet"],
    "kinrel.fleet.server": ["create_app"],
})
