"""Solve a shipped problem file and read the result back (the README's example)."""

from pathlib import Path

from codesign_nlp import load_result, solve_file

PROBLEM = Path(__file__).resolve().parents[1] / "problems" / "planar_2r_three_tasks.toml"


def main(out_dir: str = "results/example_2r") -> None:
    outcome = solve_file(PROBLEM, "ipopt", overrides={"print_level": 0}, out_dir=out_dir)
    print(outcome.result.status, outcome.record["effort_initial"], "->", outcome.record["effort_final"])
    result = load_result(out_dir)  # result.json + solution.npz, both designs rebuilt
    print(result.record["link_lengths_m"])  # {'joint1->joint2': 0.61..., 'joint2->ee': 1.96...} [m]
    print(result.array("circle/tau").shape)  # (samples, joints) torques [N m]


if __name__ == "__main__":
    main()
