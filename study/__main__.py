"""python -m study ...: the study's command line (study/cli.py), from a checkout's root,
with the checkout on PYTHONPATH, or as ``python path/to/checkout/study ...`` from anywhere."""

import sys
from pathlib import Path

_CHECKOUT = str(Path(__file__).resolve().parent.parent)
if _CHECKOUT not in sys.path:
    sys.path.insert(0, _CHECKOUT)

from study.cli import main  # noqa: E402
from study.spec import put_checkout_on_pythonpath  # noqa: E402

put_checkout_on_pythonpath()
main()
