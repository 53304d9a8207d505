"""The axisymmetric Lagrangian FEM reference of design §5 (scikit-fem mesh and mass, Numba loop)."""
from impact.kernel_cache import use_keyed_cache as _use_keyed_cache

# Before the kernels are declared: Numba's cache keyed by the kernels' sources (impact/kernel_cache.py).
_use_keyed_cache()
