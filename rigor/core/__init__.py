"""The shared lower layer: data types and small numerics that the method, the backends and the evaluation
all use (none of them imports another for these). Imports only numpy, OpenCV, ``rigor.geometry`` and
``rigor.errors``."""
