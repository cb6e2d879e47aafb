"""Jobs: one render job (frozen scene, backend, settings) in; its image files and run.json out,
rendered in a worker process of its own, or restored from the cache of finished renders.
Below every other room: atomic output, the machine fingerprint, subprocess probes."""
