"""Worker-facing API: registration, claims (leases), start, heartbeat, result upload."""
