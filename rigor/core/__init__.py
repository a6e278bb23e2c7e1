"""The shared lower layer: data types, small numerics and the JSON round trip of typed records (records.py)
that the method, the backends, the evaluation and the pipeline all use (none of them imports another for
these). Imports only numpy, OpenCV, ``rigor.geometry`` and ``rigor.errors``."""
