"""``python -m safecrl.build``: build the compiled update step and the Ant step in C now, so no
run waits on a compiler.

Prints where each build lives (one folder per source, torch or MuJoCo build and Python
environment; see ``safecrl.algos.compiled.extension_key`` and ``safecrl.envs.native.library_key``)
and exits non-zero when one cannot be built (runs then use the eager update step or the Python
Ant step: slower, the same numbers).
"""

from __future__ import annotations

import argparse
import logging
import sys
import time


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(prog="python -m safecrl.build", description=__doc__.split("\n")[0])
    parser.add_argument("--verbose", action="store_true", help="show the compiler's output")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    from safecrl.algos import compiled
    from safecrl.envs import native

    builds = [("compiled update step", compiled.build_extension, compiled.extension_dir,
               "runs will use the eager step"),
              ("Ant step in C", native.build_library, native.library_path, "Ant runs will step in Python")]
    failed = []
    for name, build, where, fallback in builds:  # each tried, whatever the other did
        t0 = time.perf_counter()
        try:
            build(verbose=args.verbose)
        except Exception as err:  # noqa: BLE001
            failed.append(f"the {name} cannot be built here ({err}); {fallback}")
            continue
        print(f"{name} ready in {time.perf_counter() - t0:.1f} s: {where()}")
    if failed:
        sys.exit("safecrl.build: " + "; ".join(failed))

if __name__ == "__main__":
    main()
