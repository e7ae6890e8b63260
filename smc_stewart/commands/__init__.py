"""Verbs of the umbrella ``smc-stewart`` command, one module per group of verbs."""
