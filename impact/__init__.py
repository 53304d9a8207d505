"""The problem both methods solve: units, case, EOS, probes, run records."""
