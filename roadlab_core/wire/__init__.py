"""Formats that cross the wire between server and worker: reference samples, run recordings, claims."""
