"""Survey tests: real app, real databases (SQLite and PostgreSQL), real browser."""
