"""The indeterminacy solvers (eq 3.29-3.31)."""
