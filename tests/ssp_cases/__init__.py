"""SSP systems of the plain-C Lag FMU, one SSP feature each (tests/test_ssp_features.py)."""
