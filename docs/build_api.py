"""Build the API reference (``wtrace`` and ``wtrace.output.viz``, which ``wtrace.viz`` names) with pdoc into a folder; fail on any warning.

Usage: ``python docs/build_api.py [OUT]`` (default ``docs/api``; ``make docs`` runs it).
Exit status 0 when the reference was written with no warning, 1 otherwise (each warning printed).
"""

from __future__ import annotations

import os
import sys
import warnings
from pathlib import Path

#: The modules documented: the package's public names and its pictures.
MODULES = ("wtrace", "wtrace.output.viz")


def build(out: Path) -> list[str]:
    """Write the reference into ``out``; returns the warnings raised while building (empty when clean)."""
    os.environ.setdefault("PDOC_ALLOW_EXEC", "1")  # an import-time platform probe runs `uname -p`
    import pdoc
    import pdoc.render

    import wtrace

    pdoc.render.configure(docformat="numpy", footer_text=f"wtrace {wtrace.__version__}", search=True)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        pdoc.pdoc(*MODULES, output_directory=Path(out))
    return [f"{w.category.__name__}: {w.message}" for w in caught
            if not issubclass(w.category, (DeprecationWarning, PendingDeprecationWarning))]


def main(argv: list[str]) -> int:
    out = Path(argv[0]) if argv else Path(__file__).resolve().parent / "api"
    problems = build(out)
    for line in problems:
        print(f"docs: warning: {line}", file=sys.stderr)
    if not problems:
        print(f"API reference written to {out}/index.html")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
