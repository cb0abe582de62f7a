"""Trials and files: the Trial, CSV and C3D readers and writers."""
