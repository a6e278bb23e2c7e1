"""Loop closure: ``retrieve`` (retrieval.py), the joint-prediction windows (jobs.py) and ``verify``
(verify.py with its gate.py and cross_side.py checks), paper §3.4-3.5."""
