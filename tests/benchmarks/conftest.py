"""Benchmark settings. DROPBENCH_BENCH_ROUNDS / _WARMUP set the rounds (smoke: 1 / 0, what
the plain test run uses); DROPBENCH_SEED_REGRESSION=no-culling switches culling off inside
the 'cascade' benchmarks -- a regression planted on purpose, to show the compare catches it;
DROPBENCH_SEED_REGRESSION=slow:F makes every GL frame F times as long (a sleep in the GL
backends' render path, backends.gl.droplets), for the measured detection rates;
DROPBENCH_SEED_REGRESSION=tint stores every benchmark's image 8 % brighter (the image gate)."""
import os

ROUNDS = int(os.environ.get("DROPBENCH_BENCH_ROUNDS", "1"))
WARMUP = int(os.environ.get("DROPBENCH_BENCH_WARMUP", "0"))
SEEDED = os.environ.get("DROPBENCH_SEED_REGRESSION", "")
