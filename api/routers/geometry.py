"""Stateless geometry endpoints: fit, register, fixture solve. No world is needed."""

from __future__ import annotations

from typing import Any

import pydantic_core
from fastapi import APIRouter, Response

from api.schemas.common import Problem
from api.schemas.geometry import (
    ContactSetCheckOut,
    FitOut,
    FitRequest,
    FixtureOut,
    FixtureRequest,
    RegisterOut,
    RegisterRequest,
)
from rworld.calibration.fixture import check_contact_set, problem_from_dict, solve_fixture
from rworld.calibration.register import pairs_from_dicts, register_features
from rworld.geometry.fitting import fit_feature
from rworld.geometry.transforms import stack_points

router = APIRouter(prefix="/geometry", tags=["geometry"])

INVALID: dict[int | str, dict[str, Any]] = {
    422: {"model": Problem, "description": "Invalid or degenerate input, with what is missing"}
}


def _json(body: dict[str, Any]) -> Response:
    # Large point sets: serialised in Rust, without re-validating a response model.
    return Response(pydantic_core.to_json(body), media_type="application/json")


@router.post(
    "/fit",
    response_model=FitOut,
    responses=INVALID,
    summary="Orthogonal least-squares fit of a feature to probed points",
)
def fit(body: FitRequest) -> Response:
    result = fit_feature(
        body.kind,
        stack_points(body.points),
        probe_radius=body.probe_radius,
        material=body.material,
        outside_point=body.outside_point,
        last_point_is_outside=body.last_point_is_outside,
    )
    return _json(result.to_dict())


@router.post(
    "/register",
    response_model=RegisterOut,
    responses=INVALID,
    summary="T_world_object from nominal and measured feature pairs (C1 / C2)",
)
def register(body: RegisterRequest) -> Response:
    pairs = pairs_from_dicts([p.model_dump() for p in body.pairs])
    result = register_features(pairs, oriented=body.oriented, method=body.method)
    return _json(result.to_dict())


@router.post(
    "/fixture/solve",
    response_model=FixtureOut,
    responses=INVALID,
    summary="Locate fixture elements from contacts relative to a known plane: every real solution",
)
def fixture_solve(body: FixtureRequest) -> Response:
    problem = problem_from_dict(body.model_dump(exclude_none=True))
    return _json(solve_fixture(problem).to_dict())


@router.post(
    "/fixture/check",
    response_model=ContactSetCheckOut,
    responses=INVALID,
    summary="Whether a planned contact set locates the fixture (document 000, Table 1)",
)
def fixture_check(body: FixtureRequest) -> dict[str, Any]:
    report = check_contact_set(problem_from_dict(body.model_dump(exclude_none=True)))
    return {
        "zero_dimensional": report.zero_dimensional,
        "free_elements": list(report.free_elements),
        "stages": [list(stage) for stage in report.stages],
    }
