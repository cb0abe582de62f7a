"""Muscles, ligaments and discs on a NeckModel: via-point paths with analytic Jacobians and the tissue laws."""
