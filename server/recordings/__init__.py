"""Recordings domain: field measurements (metadata + channels), their readers, quality checks, storage and API."""
