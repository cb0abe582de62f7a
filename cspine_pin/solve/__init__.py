"""The indeterminacy solvers (eq 3.29-3.31)."""
from .kernel import KKTResiduals, Solution, Workspace
from .optimization import SOLVERS, STATUSES, Solver, SolverResult, SolverSpec, solve

__all__ = ["KKTResiduals", "SOLVERS", "STATUSES", "Solution", "Solver", "SolverResult", "SolverSpec", "Workspace",
           "solve"]
