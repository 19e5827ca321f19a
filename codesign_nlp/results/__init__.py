"""Result folders of a solve (``result.json``, ``solution.npz``): written and read back by :mod:`.store`."""

from codesign_nlp.results.store import (
    DESIGN_LABELS,
    LoadedResult,
    load_result,
    result_record,
    solution_arrays,
    versions,
    write_result,
)

__all__ = [
    "DESIGN_LABELS",
    "LoadedResult",
    "load_result",
    "result_record",
    "solution_arrays",
    "versions",
    "write_result",
]
