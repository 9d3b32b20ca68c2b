"""Execute plans in MuJoCo (see docs/simulation.md)."""
