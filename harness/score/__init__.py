"""Score: linear images (a render, its reference, coverage) in; numbers out: the shared
metrics, the droplet-region and per-droplet scores, a user's image read as linear RGB."""
