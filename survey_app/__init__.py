"""The web survey: Flask app, SQLAlchemy models, exclusion rules, export and simulated participants (docs/survey.md)."""
