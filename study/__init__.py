"""The paper's study: its specs (``study/*.yaml``; ``spec.py`` reads them), what trains them
(``scheduler.py``: many full runs of the library, resumable, locally or on Slurm), what keeps
their results (``export.py``: exported as data, committed), the command line (``cli.py``), the
reproduction pages' builder (``pages.py``) and the scripts that read the paper's released logs. It imports the
library (``safecrl``); the library imports nothing of it. Run from a checkout's root:

    python -m study run|status|check|export|doc NAME
"""
