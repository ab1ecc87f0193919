"""The paper's published numbers (Wan et al. 2021, Tables 3, 4, 6, 7 and Experiment 3) and
the orderings it asserts with them (``CLAIMS``).

Printed beside ours in every report; never used to compute, tune or select anything.
Columns are keyed by algorithm. Table 7's row is labelled "success rate of pursuers" in
the paper, but its text calls it the evaders' success rate and it equals 100 − Table 6
(75.3 + 24.7): we read it as the evaders' escape rate.
"""

from __future__ import annotations

from dataclasses import dataclass

from pursuit.algos.variants import LABELS as LABELS  # re-exported: every algorithm's label
from pursuit.algos.variants import PAPER_ALGOS

#: The paper's three algorithms (the columns of its tables).
ALGOS = PAPER_ALGOS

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

# --------------------------------------------------------------------------- claims
HIGHER, LOWER = True, False


@dataclass(frozen=True)
class Claim:
    """One ordering the paper asserts: ``better`` beats ``worse`` on ``row`` of ``table``.

    ``higher_is_better`` is the direction in which the varied side (the pursuers in exp1 /
    Tables 3, 6 and Exp 3; the evaders in exp2 / Tables 4, 7) does better; the two numbers
    are the paper's, for ``better`` and ``worse``.
    """

    table: str
    row: str
    better: str
    worse: str
    higher_is_better: bool
    paper_better: float
    paper_worse: float


TABLE_LABELS = {
    "table3": "Table 3",
    "table4": "Table 4",
    "table6": "Table 6",
    "table7": "Table 7",
    "exp3": "Exp 3",
}

#: Every pairwise ordering of every row of Tables 3, 4, 6, 7 and Experiment 3, read from
#: the tables' numbers (three algorithms: three pairs a row). Where the paper's text and its
#: tables disagree, the table is taken: Table 4's first-capture times put IMDDPG evaders
#: above MADDPG's (27.98 vs 27.70) though the text says the reverse; Table 7's put IMDDPG
#: evaders first (32.219) though the text calls A2-MADDPG's 30.692 the maximum; Table 3's
#: maximum capture events put IMDDPG above MADDPG (2.994 vs 2.508); Table 6 prints 75.2 for
#: MADDPG where the text says 75.3.
CLAIMS: tuple[Claim, ...] = (
    Claim("table3", "return_pursuers", "a2maddpg", "maddpg", HIGHER, 103.20, 72.87),
    Claim("table3", "return_pursuers", "a2maddpg", "imddpg", HIGHER, 103.20, 42.15),
    Claim("table3", "return_pursuers", "maddpg", "imddpg", HIGHER, 72.87, 42.15),
    Claim("table3", "return_evaders", "a2maddpg", "maddpg", LOWER, -60.79, -50.47),
    Claim("table3", "return_evaders", "a2maddpg", "imddpg", LOWER, -60.79, -31.65),
    Claim("table3", "return_evaders", "maddpg", "imddpg", LOWER, -50.47, -31.65),
    Claim("table3", "first_capture_mean", "a2maddpg", "maddpg", LOWER, 24.61, 27.71),
    Claim("table3", "first_capture_mean", "a2maddpg", "imddpg", LOWER, 24.61, 32.17),
    Claim("table3", "first_capture_mean", "maddpg", "imddpg", LOWER, 27.71, 32.17),
    Claim("table3", "first_capture_max", "a2maddpg", "maddpg", LOWER, 26.802, 29.799),
    Claim("table3", "first_capture_max", "a2maddpg", "imddpg", LOWER, 26.802, 35.662),
    Claim("table3", "first_capture_max", "maddpg", "imddpg", LOWER, 29.799, 35.662),
    Claim("table3", "capture_events_mean", "a2maddpg", "maddpg", HIGHER, 4.46, 3.51),
    Claim("table3", "capture_events_mean", "a2maddpg", "imddpg", HIGHER, 4.46, 2.42),
    Claim("table3", "capture_events_mean", "maddpg", "imddpg", HIGHER, 3.51, 2.42),
    Claim("table3", "capture_events_max", "a2maddpg", "imddpg", HIGHER, 5.241, 2.994),
    Claim("table3", "capture_events_max", "a2maddpg", "maddpg", HIGHER, 5.241, 2.508),
    Claim("table3", "capture_events_max", "imddpg", "maddpg", HIGHER, 2.994, 2.508),
    Claim("table4", "return_pursuers", "a2maddpg", "maddpg", LOWER, 45.13, 72.87),
    Claim("table4", "return_pursuers", "a2maddpg", "imddpg", LOWER, 45.13, 85.97),
    Claim("table4", "return_pursuers", "maddpg", "imddpg", LOWER, 72.87, 85.97),
    Claim("table4", "return_evaders", "a2maddpg", "maddpg", HIGHER, -40.53, -50.47),
    Claim("table4", "return_evaders", "a2maddpg", "imddpg", HIGHER, -40.53, -76.93),
    Claim("table4", "return_evaders", "maddpg", "imddpg", HIGHER, -50.47, -76.93),
    Claim("table4", "first_capture_mean", "a2maddpg", "imddpg", HIGHER, 33.07, 27.98),
    Claim("table4", "first_capture_mean", "a2maddpg", "maddpg", HIGHER, 33.07, 27.70),
    Claim("table4", "first_capture_mean", "imddpg", "maddpg", HIGHER, 27.98, 27.70),
    Claim("table4", "first_capture_max", "a2maddpg", "imddpg", HIGHER, 35.819, 30.250),
    Claim("table4", "first_capture_max", "a2maddpg", "maddpg", HIGHER, 35.819, 29.799),
    Claim("table4", "first_capture_max", "imddpg", "maddpg", HIGHER, 30.250, 29.799),
    Claim("table4", "capture_events_mean", "a2maddpg", "maddpg", LOWER, 2.66, 3.51),
    Claim("table4", "capture_events_mean", "a2maddpg", "imddpg", LOWER, 2.66, 4.45),
    Claim("table4", "capture_events_mean", "maddpg", "imddpg", LOWER, 3.51, 4.45),
    Claim("table4", "capture_events_max", "a2maddpg", "maddpg", LOWER, 3.115, 3.928),
    Claim("table4", "capture_events_max", "a2maddpg", "imddpg", LOWER, 3.115, 4.898),
    Claim("table4", "capture_events_max", "maddpg", "imddpg", LOWER, 3.928, 4.898),
    Claim("table6", "success_rate_pct", "a2maddpg", "maddpg", HIGHER, 88.9, 75.2),
    Claim("table6", "success_rate_pct", "a2maddpg", "imddpg", HIGHER, 88.9, 70.4),
    Claim("table6", "success_rate_pct", "maddpg", "imddpg", HIGHER, 75.2, 70.4),
    Claim("table6", "first_capture_mean", "a2maddpg", "maddpg", LOWER, 23.698, 28.181),
    Claim("table6", "first_capture_mean", "a2maddpg", "imddpg", LOWER, 23.698, 32.219),
    Claim("table6", "first_capture_mean", "maddpg", "imddpg", LOWER, 28.181, 32.219),
    Claim("table7", "escape_rate_pct", "a2maddpg", "maddpg", HIGHER, 31.4, 24.7),
    Claim("table7", "escape_rate_pct", "a2maddpg", "imddpg", HIGHER, 31.4, 17.9),
    Claim("table7", "escape_rate_pct", "maddpg", "imddpg", HIGHER, 24.7, 17.9),
    Claim("table7", "first_capture_mean", "imddpg", "a2maddpg", HIGHER, 32.219, 30.692),
    Claim("table7", "first_capture_mean", "imddpg", "maddpg", HIGHER, 32.219, 28.181),
    Claim("table7", "first_capture_mean", "a2maddpg", "maddpg", HIGHER, 30.692, 28.181),
    Claim("exp3", "first_capture_step", "a2maddpg", "maddpg", LOWER, 13, 27),
    Claim("exp3", "first_capture_step", "a2maddpg", "imddpg", LOWER, 13, 39),
    Claim("exp3", "first_capture_step", "maddpg", "imddpg", LOWER, 27, 39),
)
