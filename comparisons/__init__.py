"""Comparisons of run records: the paper's figures, metrics and the report (design §6)."""
