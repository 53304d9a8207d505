"""The axisymmetric Lagrangian FEM reference of SPEC §5 (scikit-fem mesh and mass, Numba loop)."""
