"""``codesign animate``: render the designs of a solve performing its tasks or gait (MP4 or GIF)."""

from __future__ import annotations

import argparse
from pathlib import Path

from codesign_nlp.app.animate import AnimationSettings, animate_result

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The arguments of the subcommand."""
    parser.add_argument("result_dir", type=Path, help="folder with result.json and solution.npz")
    parser.add_argument("--task", default=None, help="only this task (default every task)")
    parser.add_argument("--out", type=Path, default=None, help="video file .mp4 or .gif (default DIR/animation.mp4)")
    parser.add_argument("--side-by-side", action="store_true", help="initial and optimised design in one frame")
    parser.add_argument("--duration", type=float, default=None,
                        help="play only the first seconds of each motion [s] (default all of it)")


def run(args: argparse.Namespace) -> int:
    """Render the initial and optimised designs of a result folder into an MP4 or GIF."""
    settings = AnimationSettings(duration_s=args.duration)
    path = animate_result(args.result_dir, args.out, task=args.task, side_by_side=args.side_by_side, settings=settings)
    print(f"wrote {path}")
    return 0
