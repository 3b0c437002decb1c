"""Rendering synthetic point-light videos (pyrender on OSMesa) with exact ground truth.

Importing this package does not import OpenGL; `scene` does, with PYOPENGL_PLATFORM=osmesa.
"""
