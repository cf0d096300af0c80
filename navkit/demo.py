"""``make demo``: a short comparison on the embedded default scenes, printed as a table.

Runs every registered planner that can be made on this install (learned planners need their
shipped checkpoints) over a few seeds of ``empty``, ``static4`` and ``static16``, and prints
SUCC, CUR, LEN, TIME and delta-theta per scenario and planner.
"""

from __future__ import annotations

import sys

import pandas as pd

from navkit.metrics import episode_metrics
from navkit.registry import follower_for, make_planner, planner_ids
from navkit.scenarios import make_scenario
from navkit.sim import run_episode

DEFAULT_PLANNERS = ("straight", "teb", "ompl", "pathrl")
SCENES = ("empty", "static4", "static16")


def main(episodes: int = 5) -> int:
    rows = []
    available = [p for p in DEFAULT_PLANNERS if p in planner_ids()]
    for pid in available:
        planner = make_planner(pid)
        for fam in SCENES:
            for seed in range(episodes):
                for ep in run_episode(
                    make_scenario(fam, seed),
                    planner,
                    follower_for(planner),
                    seed=seed,
                    planner_id=pid,
                    record_scene=False,
                ):
                    rows.append({"scenario": fam, "planner": pid, **episode_metrics(ep)})
    df = pd.DataFrame(rows)
    ok = df[df.success]
    table = df.groupby(["scenario", "planner"], sort=False).agg(
        SUCC=("success", "mean"), N=("success", "size")
    )
    table = table.join(
        ok.groupby(["scenario", "planner"]).agg(
            CUR=("curvature", "mean"),
            LEN=("length", "mean"),
            TIME=("time", "mean"),
            dtheta=("delta_theta", "mean"),
        )
    )
    with pd.option_context("display.float_format", "{:.3f}".format, "display.width", 120):
        print(table)
    print(
        "(means over successful episodes for CUR, LEN, TIME, dtheta; "
        "`navkit compare` gives intervals and paired tests)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
