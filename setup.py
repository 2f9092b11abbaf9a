"""The wheel carries the Hydra configs: ``conf/`` (with ``sweeps/`` as its ``sweep`` group)
copied into the package as ``safecrl/_conf``, so a non-editable install finds them
(safecrl/paths.py). The repository keeps its top-level ``conf/``; pyproject.toml holds the rest."""

import shutil
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

ROOT = Path(__file__).resolve().parent


class BuildPyWithConfigs(build_py):
    def run(self):
        super().run()
        if getattr(self, "editable_mode", False):  # an editable install reads conf/ in place
            return
        target = Path(self.build_lib) / "safecrl" / "_conf"
        shutil.rmtree(target, ignore_errors=True)
        # symlinks=False: conf/sweep -> ../sweeps becomes a real folder of the sweeps
        shutil.copytree(ROOT / "conf", target, symlinks=False,
                        ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))


setup(cmdclass={"build_py": BuildPyWithConfigs})
