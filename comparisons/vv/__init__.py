"""The V&V engine (design §6): metrics, convergence, validation, the declared checks and the quantities they read off a record."""
