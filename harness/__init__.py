"""The dropbench driver. Rooms, in the order data flows (each imports only those before it):
jobs (one render in its own process) -> score (metrics) -> gt (the reference) -> run (points
and sweeps) -> regress (benchmarks, A/B) and report; cli.py and doctor.py on top."""
__version__ = "0.1.0"
