"""The schema versions, one Alembic revision a file (``NNNN_name.py``), oldest first."""
