"""Regressions: benchmarks and shader numerics in; verdicts out: bench against a saved
baseline, A/B against a git revision, the per-device history, the GLSL numerics table."""
