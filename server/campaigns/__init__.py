"""Durability campaigns: ordered blocks of runs on one rig, scheduled fairly with others."""
