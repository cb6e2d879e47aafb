"""The Mitsuba 3 ground truth: variant choice (variants, llvm), the scene translation
(translate, geometry, environment), the dropletpath integrator, and the backend (backend)."""
