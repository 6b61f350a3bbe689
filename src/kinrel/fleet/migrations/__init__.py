"""Alembic migrations of the fleet database, run from package data (no alembic.ini).

:func:`kinrel.fleet.store.init_db` configures Alembic in code (``script_location =
"kinrel.fleet:migrations"``, the version table ``kinrel_schema_version``) and upgrades to the
newest revision; ``versions/`` holds one file a schema version, applied in order.
"""
