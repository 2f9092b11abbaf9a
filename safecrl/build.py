"""``python -m safecrl.build``: build the compiled update step now, so no run waits on a compiler.

Prints where the build lives (one folder per source, torch build and Python environment; see
``safecrl.algos.compiled.extension_key``) and exits non-zero when it cannot be built (runs then use
the eager step, slower but the same numbers).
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

    t0 = time.perf_counter()
    try:
        compiled.build_extension(verbose=args.verbose)
    except Exception as err:  # noqa: BLE001
        sys.exit(f"safecrl.build: the compiled update step cannot be built here ({err}); "
                 "runs will use the eager step")
    print(f"compiled update step ready in {time.perf_counter() - t0:.1f} s: {compiled.extension_dir()}")


if __name__ == "__main__":
    main()
