"""Physical elements of the damper: pure functions from CasADi symbols (or floats) to expressions."""
