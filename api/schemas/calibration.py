"""Features, measurements, calibration, history and revert."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import Field

from api.schemas.common import FiniteFloat, Strict, Vector3
from api.schemas.geometry import FeatureKind


class FeatureCreate(Strict):
    name: str = Field(
        pattern=r"^[A-Za-z0-9_][A-Za-z0-9_.\-]{0,127}$", description="Unique in the world."
    )
    kind: FeatureKind
    nominal: dict[str, Any] = Field(
        description="Canonical geometry in the node's frame: plane {normal, offset}, line "
        "{point, direction}, circle {center, normal, radius}, sphere {center, radius}, "
        "cylinder {point, direction, radius}, point {center}."
    )
    tolerance: FiniteFloat | None = Field(
        default=None, gt=0, description="Largest acceptable fit rms (m); above it, flagged."
    )


class MeasurementCreate(Strict):
    points: list[Any] = Field(description="Probe-centre points in the world frame (m).")
    probe_radius: FiniteFloat = Field(default=0.0, ge=0.0)
    material: Literal["outside", "inside"] = "outside"
    outside_point: Vector3 | None = None
    last_point_is_outside: bool = False


class CalibrateRequest(Strict):
    features: list[str] = Field(min_length=1, description="Features of this node.")
    oriented: bool = Field(default=True, description="C2 (true) or C1 (false).")
    method: Literal["orthogonal", "unconstrained"] = "orthogonal"
    apply: bool = Field(default=False, description="Write the correction; else a preview.")
    accept_flagged: bool = Field(
        default=False, description="Use measurements the quality gates flagged."
    )
    requested_by: str | None = Field(default=None, description="Who asks (for the history).")


class RevertRequest(Strict):
    to: str | int = Field(
        default="nominal", description="'nominal', or the id of a calibration record."
    )
    requested_by: str | None = None


class ConditionRequest(Strict):
    """Condition an auxiliary frame on a feature (document 001, section 5)."""

    feature: str
    type: Literal["C3", "C4", "C5", "C6", "C7", "C8", "C9", "C10", "C11", "C12", "C13"]
    apply: bool = True
    source: Literal["measured", "nominal"] = Field(
        default="measured",
        description="The feature's latest measurement (remembered: re-derived when it is "
        "measured again or its owner recalibrated), or its nominal geometry (once).",
    )
