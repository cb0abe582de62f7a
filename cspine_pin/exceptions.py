"""The exceptions of cspine-pin: each says which input or stage went wrong."""

from __future__ import annotations


class CspinePinError(Exception):
    """Base class of every error this package raises on purpose."""


class InvalidInputError(CspinePinError, ValueError):
    """An input value is wrong; ``field`` names it (an argument, a column, a channel, a file)."""

    def __init__(self, field: str, problem: str) -> None:
        self.field = field
        self.problem = problem
        super().__init__(f"{field}: {problem}")


class OutOfRangeOfMotionError(InvalidInputError):
    """A posture puts a level beyond its range of motion (Tables 2.14-2.16) by more than the tolerance."""


class ModelBuildError(CspinePinError):
    """The model could not be built from its xacro and data files."""


class ConvergenceError(CspinePinError):
    """An iterative solve (inverse kinematics, optimisation) did not reach its tolerance."""


class UsageError(CspinePinError):
    """A command line that argparse cannot parse (the ``cspine`` command exits 2)."""
