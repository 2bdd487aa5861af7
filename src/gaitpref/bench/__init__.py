"""`gaitpref bench ...`: benchmarks that print figures (speed targets live here, not in
tests). The top layer: may import every package."""
