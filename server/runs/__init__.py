"""Runs: one reference on one rig with one controller; lifecycle, leases, retries, results."""
