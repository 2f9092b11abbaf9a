"""The paper's study: its specs (``study/*.yaml``), the runner that trains them (``runner.py``:
many full runs of the library, resumable, exported as data, committed), the reproduction pages'
builder (``pages.py``) and the scripts that read the paper's released logs. It imports the
library (``safecrl``); the library imports nothing of it. Run from a checkout's root:

    python -m study run|status|check|export|doc NAME
"""
