"""The analyses of particular questions (design §6), each with its own command (`jetbench analyse NAME`, comparisons.ANALYSES) or report section."""
