"""Fits: harmonic models of one recording channel and window, with their quality (metrics, spectra, R^2 vs K)."""
