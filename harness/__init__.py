"""The dropbench driver: CLI, runs, metrics, timing, reports."""
__version__ = "0.1.0"
