"""The scripts in examples/ run and give what they promise (they are the package's Python-API examples)."""

import importlib.util
import json
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
README = Path(__file__).resolve().parents[1] / "README.md"


def _load(name: str):
    spec = importlib.util.spec_from_file_location(f"example_{name}", EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_solve_problem_file_example_writes_and_reads_the_result(tmp_path, capsys):
    """examples/solve_problem_file.py solves the 2-R file, writes the result and reads it back."""
    _load("solve_problem_file").main(str(tmp_path / "out"))
    record = json.loads((tmp_path / "out" / "result.json").read_text())
    assert record["success"] and record["effort_final"] < record["effort_initial"]
    assert "Solve_Succeeded" in capsys.readouterr().out


def test_design_from_urdf_example_lowers_the_effort_and_tracks():
    """examples/design_from_urdf.py converges, lowers the effort and tracks the circle within its band."""
    out = _load("design_from_urdf").main()
    result = out["result"]
    assert result.success and result.effort_final < result.effort_initial
    assert out["tracking_rms_m"] <= 2e-4  # two tracked axes, each within 1e-4 m


def test_design_jacobian_example_agrees_with_finite_differences():
    """examples/design_jacobian.py finds the analytic design Jacobian within 1e-7 of finite differences."""
    assert _load("design_jacobian").main() < 1e-7


def test_readme_example_is_copied_from_the_script():
    """Every line of the README's Python example appears in examples/solve_problem_file.py."""
    text = README.read_text()
    start = text.index("```python\n", text.index("## Python API")) + len("```python\n")
    snippet = text[start: text.index("```", start)]
    script = (EXAMPLES / "solve_problem_file.py").read_text()
    lines = [line.strip() for line in snippet.splitlines() if line.strip()]
    assert 5 <= len(lines) <= 12
    assert all(line in script for line in lines), [line for line in lines if line not in script]
