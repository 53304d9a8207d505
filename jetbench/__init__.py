"""The `jetbench` command (a console entry point over the packages' own commands) and the
bundled case files, so an installed copy runs from any directory:
`jetbench run sph paper --out D`, `jetbench report ...`, `jetbench study ...`."""
