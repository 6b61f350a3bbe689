"""Alembic environment: run the migrations on the connection kinrel.fleet.store hands over."""
from alembic import context

connection = context.config.attributes["connection"]
context.configure(connection=connection, target_metadata=None,
                  version_table=context.config.get_main_option("version_table") or "kinrel_schema_version",
                  render_as_batch=True)
with context.begin_transaction():
    context.run_migrations()
