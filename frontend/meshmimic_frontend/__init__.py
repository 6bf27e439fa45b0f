"""MeshMimic Studio front end: π³ + SAM2 + SAM 3D Body on a video, written in the
layout that ``meshmimic import`` reads.

Everything except :mod:`meshmimic_frontend.models` is plain numpy / Pillow code;
``models`` imports torch and the three official repositories only when inference
actually runs.
"""

__version__ = "0.1.0"

from .errors import FrontendError  # noqa: F401
