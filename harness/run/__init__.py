"""Runs and sweeps: scenes, backend names and settings in; scored points (point.json) out.
The layer that composes: each point's renders (jobs), its reference (gt), its scores (score)."""
