"""The SPH particle method of design §4 (3D, Numba)."""
