"""The paper's four task-space controllers (Table 1, errata-corrected), the quintic
Cartesian planner and their slaves."""

from onorbit_cosim.control.controller import (
    NULL_SPACE_GAINS,
    TABLE4_GAINS,
    Gains,
    Mismatch,
    TaskSpaceController,
    perturbed_tree,
)
from onorbit_cosim.control.laws import LAW_NAMES, controller_function, law_number
from onorbit_cosim.control.planner import PoseTrajectory

__all__ = [
    "LAW_NAMES", "NULL_SPACE_GAINS", "TABLE4_GAINS", "Gains", "Mismatch", "PoseTrajectory",
    "TaskSpaceController", "controller_function", "law_number", "perturbed_tree",
]
