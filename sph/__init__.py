"""The SPH particle method of SPEC §4 (3D, Numba)."""
