"""Ground truth: a frozen scene and a reference request in; the reference out: shards rendered
as jobs, their estimate, the floor that says how far it is from the truth, the knob study."""
