"""A member's status and the reason for it: the codes stored in the zarr store and set by the
kernels (``kernels.codes`` derives its Warp constants from these enums)."""

from __future__ import annotations

from enum import IntEnum


class Status(IntEnum):
    RUNNING = 0
    ARRESTED = 1  # the whole layer is at rest inside the chute
    LEFT_CHUTE = 2  # material passed the chute end (the rest, if any, is at rest)
    LIMIT_REACHED = 3  # time or step limit before arrest
    FAILED = 4  # the numerics went wrong for this member (see Reason)


class Reason(IntEnum):
    NONE = 0
    TIME_LIMIT = 1
    STEP_LIMIT = 2
    NOT_FINITE = 3
    NEGATIVE_DEPTH = 4
    VELOCITY_BLOWUP = 5
    ALL_MASS_LEFT = 6
    PART_OF_MASS_LEFT = 7  # set on the host (SlumpSolver.result), never by a kernel
    NO_MASS_MOVING = 8  # arrested: no depth changed for Rheology.steady_depth_time, some q != 0
