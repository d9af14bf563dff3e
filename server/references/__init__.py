"""References: rig-safe front/rear displacement references made from fits or uploaded samples."""
