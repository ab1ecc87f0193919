"""The paper's published numbers (Wan et al. 2021, Tables 3, 4, 6, 7 and Experiment 3).

Printed beside ours in every report; never used to compute, tune or select anything.
Columns are keyed by algorithm. Table 7's row is labelled "success rate of pursuers" in
the paper, but its text calls it the evaders' success rate and it equals 100 − Table 6
(75.3 + 24.7): we read it as the evaders' escape rate.
"""

from __future__ import annotations

ALGOS = ("imddpg", "maddpg", "a2maddpg")
LABELS = {"imddpg": "IMDDPG", "maddpg": "MADDPG", "a2maddpg": "A2-MADDPG"}

#: Table 3 (Experiment 1: pursuers by each algorithm vs MADDPG evaders, episodes 40k–50k).
TABLE3 = {
    "return_pursuers": {"imddpg": 42.15, "maddpg": 72.87, "a2maddpg": 103.20},
    "return_evaders": {"imddpg": -31.65, "maddpg": -50.47, "a2maddpg": -60.79},
    "first_capture_mean": {"imddpg": 32.17, "maddpg": 27.71, "a2maddpg": 24.61},
    "first_capture_max": {"imddpg": 35.662, "maddpg": 29.799, "a2maddpg": 26.802},
    "capture_events_mean": {"imddpg": 2.42, "maddpg": 3.51, "a2maddpg": 4.46},
    "capture_events_max": {"imddpg": 2.994, "maddpg": 2.508, "a2maddpg": 5.241},
}

#: Table 4 (Experiment 2: evaders by each algorithm vs MADDPG pursuers, episodes 40k–50k).
TABLE4 = {
    "return_pursuers": {"imddpg": 85.97, "maddpg": 72.87, "a2maddpg": 45.13},
    "return_evaders": {"imddpg": -76.93, "maddpg": -50.47, "a2maddpg": -40.53},
    "first_capture_mean": {"imddpg": 27.98, "maddpg": 27.70, "a2maddpg": 33.07},
    "first_capture_max": {"imddpg": 30.250, "maddpg": 29.799, "a2maddpg": 35.819},
    "capture_events_mean": {"imddpg": 4.45, "maddpg": 3.51, "a2maddpg": 2.66},
    "capture_events_max": {"imddpg": 4.898, "maddpg": 3.928, "a2maddpg": 3.115},
}

#: Table 6 (Experiment 4: exp1 policies, 1,000 random test episodes).
TABLE6 = {
    "success_rate_pct": {"imddpg": 70.4, "maddpg": 75.2, "a2maddpg": 88.9},
    "first_capture_mean": {"imddpg": 32.219, "maddpg": 28.181, "a2maddpg": 23.698},
}

#: Table 7 (Experiment 5: exp2 policies, 1,000 random test episodes); see the module note.
TABLE7 = {
    "escape_rate_pct": {"imddpg": 17.9, "maddpg": 24.7, "a2maddpg": 31.4},
    "first_capture_mean": {"imddpg": 32.219, "maddpg": 28.181, "a2maddpg": 30.692},
}

#: Experiment 3 (Table 5 start, Fig 13): steps until the pursuers first reach the evader.
EXP3_STEPS = {"imddpg": 39, "maddpg": 27, "a2maddpg": 13}

TRAINING_ROWS = (
    ("return_pursuers", "Average return value of pursuers"),
    ("return_evaders", "Average return value of evader"),
    ("first_capture_mean", "Average value of earliest pursuit time (steps)"),
    ("first_capture_max", "Maximum value of earliest pursuit time (steps)"),
    ("capture_events_mean", "Average successful number of the pursuers"),
    ("capture_events_max", "Maximum successful number of the pursuers"),
)
