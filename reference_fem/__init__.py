"""The axisymmetric Lagrangian FEM reference of design §5 (scikit-fem mesh and mass, Numba loop)."""
