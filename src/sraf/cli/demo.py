"""``sraf demo``: choose a formation and plan it across a built-in paper-like 20x20 map."""

from __future__ import annotations

import sys

from ..model.formation import DEFAULT_ROBOTS
from ..model.maps import paper_environment
from ..search.compiling import compile_aside
from ..search.ranking import choose
from ..settings import MODELS
from .outputs import add_output_arguments, check_targets, output_targets, write_outputs
from .plan import CHOICE_ROTATION_STEPS, format_plan

__all__ = ["register", "ascii_map"]


def register(sub) -> None:
    p = sub.add_parser("demo", help=f"plan a {DEFAULT_ROBOTS}-robot team across a built-in paper-like 20x20 map",
                       description=__doc__)
    p.add_argument("--seed", type=int, default=1, help="seed of the built-in map (default 1)")
    p.add_argument("--robots", type=int, default=DEFAULT_ROBOTS, metavar="N",
                   help=f"robots in the team; every built-in formation of N robots is tried (default {DEFAULT_ROBOTS})")
    # the demo shows the paper's swept-square model, not the library's default
    p.add_argument("--model", default="continuous", help=f"{' | '.join(MODELS)} (default continuous)")
    p.add_argument("--quiet", "-q", action="store_true", help="no progress display on the terminal")
    add_output_arguments(p)  # --plot demo.png to look at the plan, --animate, --bag
    p.set_defaults(func=run)


def ascii_map(harm, cells) -> str:
    """The map as shades (' .:-=+*#%@' from harm 0 to 1) with the robots' cells as digits."""
    shades = " .:-=+*#%@"
    grid = [[shades[min(9, int(h * 10))] for h in row] for row in harm]
    for step in cells:
        for i, (r, c) in enumerate(step):
            grid[r][c] = str(i % 10)
    return "\n".join("|" + "".join(row) + "|" for row in grid)


def run(args) -> int:
    check_targets(output_targets(args))
    compile_aside(args.model)  # a first run: the search's kernels compile on the second core meanwhile
    tmap = paper_environment(args.seed)
    choice = choose(tmap, robots=args.robots, rotation_steps=CHOICE_ROTATION_STEPS, model=args.model)
    write_outputs(args, choice.best, tmap)
    sys.stdout.write(f"sraf demo: {args.robots} robots cross {tmap.name}, a paper-like 20x20 threat map,\n"
                     "from the bottom edge to the top edge; every built-in formation, rotation steps "
                     f"{', '.join(map(str, CHOICE_ROTATION_STEPS))}.\n\n")
    sys.stdout.write(format_plan(choice.best, choice))
    sys.stdout.write("\nmap (harm ' ' = 0 ... '@' = 1; digits = robots along the plan):\n")
    sys.stdout.write(ascii_map(tmap.harm, choice.best.cells) + "\n")
    return 0
