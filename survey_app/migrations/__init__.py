"""Alembic migration scripts, shipped inside the package so an installed survey can upgrade itself."""
