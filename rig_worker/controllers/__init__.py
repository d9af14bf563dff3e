"""Rig position controllers: adaptive backstepping (paper Eq. 8-16, extended), fixed backstepping, PID + velocity feed-forward."""
