"""Result folders of a solve (``result.json``, ``solution.npz``): written and read back by :mod:`.store`."""

from codesign_nlp.results.store import (
    DESIGN_LABELS,
    RESULT_FILE,
    SOLUTION_FILE,
    LoadedResult,
    check_output_folder,
    load_result,
    result_record,
    solution_arrays,
    versions,
    write_result,
)

__all__ = [
    "DESIGN_LABELS",
    "LoadedResult",
    "RESULT_FILE",
    "SOLUTION_FILE",
    "check_output_folder",
    "load_result",
    "result_record",
    "solution_arrays",
    "versions",
    "write_result",
]
