"""Regenerate every figure under docs/figures/ (the PNGs the README and the guides show).

Run from the repository root, in an environment with the `plot` extra:

    python docs/figures/make_figures.py            # all of them (~5 min on 2 cores)
    python docs/figures/make_figures.py exp-6.3    # only the figures whose name starts so

Each figure is one command, listed in FIGURES below (``omni-base-sim ...``, or a script of the
repository such as a bench, run with this Python), each given ``--plot FILE``; so a figure and
the command a guide quotes for it cannot differ. A new figure gets its line here.

The PNGs are committed, so each is then re-encoded with a 256-colour palette (Pillow, which
matplotlib installs): line plots lose nothing visible and two thirds of their size, under the
150 KB test/test_doc_links.py allows. That test also checks that every image the docs show is
tracked and that every figure here has its command.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from omni_base.tools import sim_cli

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
CLI = "omni-base-sim"

# file name -> its command: omni-base-sim's arguments, or a script (relative to the repository
# root) and its arguments; "--plot FILE" is appended.
FIGURES: dict[str, list[str]] = {
    # The README's picture: the paper's §6.3 circle on the realistic plant.
    "exp-6.3-realistic.png": [CLI, "run", "exp-6.3", "--plant", "realistic"],
    # docs/dynamics.md: the four plants (the comparison table's figure).
    "plant-comparison.png": [CLI, "compare"],
    # docs/dynamics.md: the K_p x K_I sweep on the dynamic plant with the board's default loop.
    "sweep-exp-6.3-dynamic.png": [
        CLI,
        "sweep",
        "exp-6.3",
        "--kp",
        "1:10:19",
        "--ki",
        "0:1:11",
        "--plant",
        "dynamic",
    ],
    # docs/calibration-and-tuning.md: a wheel's speed step before and after tune (~6 min).
    "tune-step.png": ["bench/bench_tune.py"],
}


def shrink(path: Path) -> None:
    """Re-encode a PNG with a 256-colour palette (a plot has far fewer distinct colours)."""
    from PIL import Image  # matplotlib's own dependency: present wherever --plot works

    with Image.open(path) as image:
        palette = image.convert("RGB").quantize(colors=256, method=Image.Quantize.MEDIANCUT)
    palette.save(path, optimize=True)


def main(argv: list[str] | None = None) -> int:
    prefixes = argv if argv is not None else sys.argv[1:]
    for name, command in FIGURES.items():
        if prefixes and not any(name.startswith(p) for p in prefixes):
            continue
        path = HERE / name
        print(f"== {' '.join(command)} --plot {path.relative_to(ROOT)}")
        if command[0] == CLI:
            status = sim_cli.main([*command[1:], "--plot", str(path)])
        else:
            script = [sys.executable, str(ROOT / command[0]), *command[1:]]
            status = subprocess.run(
                [*script, "--plot", str(path)], cwd=ROOT, check=False
            ).returncode
        if status != 0:
            return status
        shrink(path)
        print(f"   {path.stat().st_size / 1024:.0f} KiB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
