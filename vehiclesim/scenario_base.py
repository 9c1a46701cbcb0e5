"""What every part of the scenario schema shares: the frozen model base, its error, and
the numeric aliases (units are in each field's name)."""

from __future__ import annotations

from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field

Vec3 = tuple[float, float, float]
NonNegative = Annotated[float, Field(ge=0)]


class ScenarioError(ValueError):
    """A scenario file that cannot be used; the message names the field."""


class FrozenModel(BaseModel):
    # allow_inf_nan=False: a NaN or inf anywhere (TOML has both) is an error naming the
    # field, also where the field has no range of its own
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)
