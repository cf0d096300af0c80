"""The README's picture: PathRL and the SAC velocity policy on the same scene.

::

    python docs/scripts/front_figure.py [--scenario static16] [--seed 3]
                                        [--out docs/img/pathrl_vs_sac.png]

Runs the shipped ``pathrl`` planner (with its own follower) and the shipped ``sac`` velocity
policy on one generated scene and draws, left, both driven paths on the scene and, right, each
robot's front-wheel angle [rad] over time, with each method's delta-theta (mean absolute
change of the front-wheel angle per 0.1 s step, :mod:`navkit.metrics`) in the legend.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from navkit.metrics import episode_metrics
from navkit.registry import follower_spec_for, make_follower, make_planner
from navkit.scenarios import make_scenario
from navkit.sim import run_episode

METHODS = (("PathRL", "pathrl", "tab:blue"), ("SAC (velocity)", "sac", "tab:orange"))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--scenario", default="static16")
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--out", default="docs/img/pathrl_vs_sac.png")
    a = ap.parse_args(argv)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle, Polygon, Rectangle

    from navkit.config import NavkitError
    from navkit.geometry import rect_corners

    try:
        sc = make_scenario(a.scenario, a.seed)
    except NavkitError as e:
        print(f"front_figure: --scenario: {e}", file=sys.stderr)
        return 2
    fig, (ax, ax2) = plt.subplots(
        1, 2, figsize=(9, 4.2), dpi=100, gridspec_kw={"width_ratios": [1, 1.7]}
    )
    w, h = sc.arena
    ax.set_aspect("equal")
    ax.add_patch(Rectangle((0, 0), w, h, fill=False, lw=2 if sc.walls else 0.5, ec="k"))
    for c in sc.circles:
        ax.add_patch(Circle(c[:2], c[2], color="0.35"))
    if sc.rects:
        for corners in rect_corners(sc.rects_array):
            ax.add_patch(Polygon(corners, closed=True, color="0.35"))
    seen: list[np.ndarray] = []
    for label, spec, colour in METHODS:
        planner = make_planner(spec)
        f = follower_spec_for(planner, None)
        follower = None if f == "none" else make_follower(f)
        ep = run_episode(sc, planner, follower, a.seed, planner_id=spec, follower_id=f)[0]
        m = episode_metrics(ep)
        dtheta = float(m["delta_theta"])
        tag = f"{label}: {ep.outcome.value}, delta-theta {dtheta:.3f} rad/step"
        ax.plot(ep.states[:, 0], ep.states[:, 1], "-", color=colour, lw=1.8)
        t = np.arange(len(ep.states)) * ep.dt
        ax2.plot(t, ep.states[:, 4], "-", color=colour, lw=1.2, label=tag)
        print(tag)
        seen.append(ep.states[:, :2])
    start, goal = sc.robots[0].start, sc.robots[0].goal
    ax.plot(start[0], start[1], "ko", ms=5)
    ax.plot(goal[0], goal[1], "k*", ms=12)
    lo = np.min([s.min(axis=0) for s in seen], axis=0) - 1.0
    hi = np.max([s.max(axis=0) for s in seen], axis=0) + 1.0
    ax.set_xlim(max(-0.2, lo[0]), min(w + 0.2, hi[0]))
    ax.set_ylim(max(-0.2, lo[1]), min(h + 0.2, hi[1]))
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(f"{a.scenario}, seed {a.seed} (start o, goal *)", fontsize=9)
    ax2.set_xlabel("time [s]")
    ax2.set_ylabel("front-wheel angle [rad]")
    ax2.set_title("steering over the episode", fontsize=9)
    ax2.grid(alpha=0.3)
    ax2.legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(a.out)
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
