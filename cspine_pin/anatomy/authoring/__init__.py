"""Authoring aids: the bone meshes built from the landmarks, and clearance of paths against them."""
