"""Quick reproduction of the thesis's chapter 4 for CI: ``codesign reproduce all --quick``.

Usage: ``python scripts/reproduce_quick.py [OUT_DIR]`` (default
``results/reproduce_quick``). Every solve runs with the reduced iteration
limits of ``codesign_nlp.app.reproduce.QUICK_ITERATIONS`` (the numbers are not
converged); exit 0 when every step ran, 2 when one failed.
"""

from __future__ import annotations

import sys

from codesign_nlp.app.cli import main as codesign_main


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    out = argv[0] if argv else "results/reproduce_quick"
    return codesign_main(["reproduce", "all", "--quick", "--out", out])


if __name__ == "__main__":
    sys.exit(main())
