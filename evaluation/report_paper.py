"""The PathRL paper's reference numbers: its methods and the values of its Tables I-V.

Every table of the report puts these beside our measurement; ``report_page`` says, cell by
cell, whether the paper's value lies inside our 95 % interval.
"""

from __future__ import annotations

#: Method label -> planner spec. Learned planners load their shipped checkpoints; TEB runs
#: with its functions compiled (``jit``: the same solves, about 30 % less CPU, compiled once
#: per machine into navkit's cache).
METHODS: dict[str, str] = {
    "PPO": "ppo",
    "SAC": "sac",
    "PSD": "psd",
    "PathRL": "pathrl",
    "TEB": "teb:jit=true",
    "OMPL": "ompl",
}
LEARNED = ("PPO", "SAC", "PSD", "PathRL")

SCEN_LABELS = {
    "static16": "Static (16 obstacles)",
    "static24": "Static (24 obstacles)",
    "dyn4x4": "4 obstacles + 4 pedestrians",
    "ped6": "6 pedestrians",
    "agents8": "8 agents",
    "long_routes": "Long routes, 25-35 pedestrians",
    "long_routes_static": "Long routes, static",
}

PaperCells = dict[tuple[str, str], dict[str, float]]


def _t1(**rows: tuple[float, float, float, float]) -> dict[str, dict[str, float]]:
    return {m: dict(zip(("SUCC", "CUR", "LEN", "TIME"), v, strict=True)) for m, v in rows.items()}


_TABLE1_BY_SCEN = {
    "static16": _t1(
        PPO=(0.979, 1.237, 5.209, 9.177),
        SAC=(0.972, 1.418, 5.486, 9.474),
        PSD=(0.975, 1.219, 5.136, 9.164),
        PathRL=(0.985, 0.691, 4.804, 7.522),
    ),
    "static24": _t1(
        PPO=(0.960, 1.454, 5.292, 9.113),
        SAC=(0.941, 1.571, 5.761, 10.004),
        PSD=(0.958, 1.405, 5.307, 9.154),
        PathRL=(0.968, 0.772, 5.281, 8.249),
    ),
    "dyn4x4": _t1(
        PPO=(0.850, 2.519, 6.921, 11.850),
        SAC=(0.889, 1.538, 6.858, 11.533),
        PSD=(0.911, 1.584, 7.483, 12.988),
        PathRL=(0.889, 0.904, 8.431, 12.632),
    ),
    "ped6": _t1(
        PPO=(0.769, 2.027, 7.587, 14.103),
        SAC=(0.894, 1.462, 8.452, 14.224),
        PSD=(0.926, 1.387, 9.094, 15.867),
        PathRL=(0.875, 0.836, 14.41, 20.268),
    ),
    "agents8": _t1(
        PPO=(0.879, 2.197, 6.171, 11.832),
        SAC=(0.947, 3.869, 7.004, 12.702),
        PSD=(0.909, 1.928, 7.409, 12.364),
        PathRL=(0.998, 0.705, 7.567, 11.642),
    ),
}
PAPER_TABLE1: PaperCells = {
    (s, m): v for s, rows in _TABLE1_BY_SCEN.items() for m, v in rows.items()
}
PAPER_TABLE2: PaperCells = {
    (s, m): {"dtheta": v}
    for s, rows in {
        "static24": {"PPO": 0.5527, "SAC": 0.5584, "PSD": 0.5498, "PathRL": 0.0093},
        "dyn4x4": {"PPO": 0.8983, "SAC": 0.5047, "PSD": 0.4763, "PathRL": 0.0114},
        "agents8": {"PPO": 1.2490, "SAC": 1.1156, "PSD": 1.0271, "PathRL": 0.0023},
    }.items()
    for m, v in rows.items()
}
#: The paper's NCOLL in Table III is a count over its 40 (static) / 20 (dynamic) runs.
PAPER_TABLE3: PaperCells = {
    ("long_routes_static", "PathRL"): {"SUCC": 0.900, "NCOLL": 3, "TIME": 65.326},
    ("long_routes_static", "TEB"): {"SUCC": 0.825, "NCOLL": 5, "TIME": 77.368},
    ("long_routes", "PathRL"): {"SUCC": 0.850, "NCOLL": 5, "TIME": 76.331},
    ("long_routes", "TEB"): {"SUCC": 0.750, "NCOLL": 8, "TIME": 79.606},
}
PAPER_TABLE4: PaperCells = {
    ("dyn4x4", "PathRL, path-based frames"): {
        "SUCC": 0.889,
        "CUR": 0.993,
        "LEN": 8.758,
        "TIME": 12.632,
    },
    ("dyn4x4", "PathRL, sensor-based frames"): {
        "SUCC": 0.837,
        "CUR": 1.469,
        "LEN": 7.905,
        "TIME": 11.590,
    },
}
PAPER_TABLE5: PaperCells = {
    ("static24", "PathRL with r_straight"): {
        "SUCC": 0.968,
        "CUR": 0.772,
        "LEN": 5.281,
        "TIME": 8.249,
    },
    ("static24", "PathRL without r_straight"): {
        "SUCC": 0.936,
        "CUR": 2.014,
        "LEN": 7.227,
        "TIME": 11.460,
    },
    ("dyn4x4", "PathRL with r_straight"): {
        "SUCC": 0.889,
        "CUR": 0.904,
        "LEN": 8.758,
        "TIME": 12.632,
    },
    ("dyn4x4", "PathRL without r_straight"): {
        "SUCC": 0.847,
        "CUR": 2.461,
        "LEN": 9.408,
        "TIME": 15.079,
    },
}

#: Table id -> the paper's cells (the report's tables VI and VII are ours, not the paper's).
PAPER_BY_TABLE: dict[str, PaperCells] = {
    "table1": PAPER_TABLE1,
    "table2": PAPER_TABLE2,
    "table3": PAPER_TABLE3,
    "table4": PAPER_TABLE4,
    "table5": PAPER_TABLE5,
}
