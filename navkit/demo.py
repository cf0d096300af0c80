"""``make demo``: a short comparison on the embedded default scenes, printed as a table.

Runs ``straight``, ``teb``, ``ompl`` and the shipped ``pathrl`` over a few episodes of
``empty``, ``static4`` and ``static16`` as ``navkit compare`` does (the same episode runner, the
test seeds of the seed plan, the table's one aggregation: SUCC, CUR, LEN, TIME and delta-theta
with intervals). The episodes and tables go to ``runs/demo`` (``navkit compare --out``), so
running the demo again reuses every stored episode.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

from navkit import cli

DEFAULT_PLANNERS = ("straight", "teb", "ompl", "pathrl")
SCENES = ("empty", "static4", "static16")


def compare_argv(episodes: int, out: str, planners: Sequence[str] = DEFAULT_PLANNERS) -> list[str]:
    """The ``navkit compare`` command line of the demo."""
    return [
        "compare",
        "--planners",
        ",".join(planners),
        "--scenarios",
        ",".join(SCENES),
        "--episodes",
        str(episodes),
        "--out",
        out,
    ]


def main(episodes: int = 5, out: str = "runs/demo") -> int:
    """Run the demo comparison into ``out``; the exit status of ``navkit compare``."""
    return cli.main(compare_argv(episodes, out))


if __name__ == "__main__":
    sys.exit(main())
