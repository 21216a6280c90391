"""Persistence: SQLAlchemy models, the SQLite engine and migrations, blobs and archives."""
