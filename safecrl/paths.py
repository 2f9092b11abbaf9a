"""Where safecrl's Hydra configs live: the repository's ``conf/`` in a checkout (an editable
install), else the copy a wheel carries inside the package (``safecrl/_conf``, with the sweeps
of ``sweeps/`` as its ``sweep`` group). Imported by the entry points, importing nothing of safecrl."""

from __future__ import annotations

from pathlib import Path

_PACKAGE = Path(__file__).resolve().parent
_CHECKOUT_CONF = _PACKAGE.parent / "conf"


def _config_dir() -> Path:
    if (_CHECKOUT_CONF / "config.yaml").exists():
        return _CHECKOUT_CONF
    return _PACKAGE / "_conf"


CONFIG_PATH = _config_dir()
CONFIG_DIR = str(CONFIG_PATH)
SWEEPS_DIR = CONFIG_PATH / "sweep"  # conf/sweep is sweeps/ (a link in the checkout, a copy in a wheel)
