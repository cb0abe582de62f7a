"""Shared fixtures: models are built once per session (a build runs xacro and parses the URDF)."""

import functools

import pytest
from threadpoolctl import threadpool_limits

from cspine_pin import NeckModel

# the model's matrices are small: one BLAS thread, as the command line and run_trial use
threadpool_limits(limits=1)


@functools.lru_cache(maxsize=None)
def build(percentile: float = 50.0, sex: str = "male", helmet: str = "none") -> NeckModel:
    return NeckModel.build(percentile=percentile, sex=sex, helmet=helmet)


@pytest.fixture(scope="session")
def neck() -> NeckModel:
    return build()


@pytest.fixture(scope="session")
def neck_evaluator(neck):
    """A NeckEvaluator of the default model (its anatomy built once)."""
    from cspine_pin.pipeline import NeckEvaluator
    return NeckEvaluator(neck)


@pytest.fixture(scope="session")
def viz_result():
    """A short flex45 result with soft and failed frames marked, for the viewer's tests (issue 17)."""
    from viz_support import short_result
    return short_result()
