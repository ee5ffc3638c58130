"""The episode log's records as pydantic models: what each line may hold, and the errors
that name the file, the line and the field (the format is in docs/log-format.md; the
reader and the writer are in :mod:`mirl_env.logs`)."""

from __future__ import annotations

import json
import reprlib
from collections.abc import Iterable, Mapping
from datetime import datetime
from typing import Annotated, Any, Literal, TypeVar, get_args

import numpy as np
import numpy.typing as npt
from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    Field,
    StrictFloat,
    StrictInt,
    StrictStr,
    ValidationError,
    ValidationInfo,
    model_serializer,
    model_validator,
)
from pydantic_core import PydanticCustomError

from mirl_env.constants import N_ACTIONS, N_HEADINGS
from mirl_env.errors import LogError

__all__ = [
    "LOG_FORMAT",
    "LOG_VERSION",
    "OUTCOMES",
    "EndRecord",
    "HeaderRecord",
    "LogError",
    "RecordSequence",
    "StepRecord",
    "Truth",
    "json_record",
    "validate_record",
]

LOG_FORMAT = "mirl-episode-log"
LOG_VERSION = 1
Outcome = Literal["goal", "detected", "timeout", "stopped"]
#: Allowed values of the end record's ``outcome``.
OUTCOMES: tuple[str, ...] = get_args(Outcome)

IntArray = npt.NDArray[np.int64]


# --- the records, validated alike by writer (ValueError) and reader (LogError) ---------------------------


Count = Annotated[StrictInt, Field(ge=0)]  # strict: bools, floats and strings are refused
Index = Annotated[StrictInt, Field(ge=0, lt=2**63)]  # read into int64 arrays: larger values are refused, not overflowed
Action = Annotated[StrictInt, Field(ge=0, lt=N_ACTIONS)]
Name = Annotated[StrictStr, Field(min_length=1)]


def _agents(info: ValidationInfo) -> tuple[str, ...]:
    """The header's agents: the validation context of the body's records."""
    return tuple((info.context or {}).get("agents", ()))


def _by_agent(value: Any, info: ValidationInfo) -> Any:
    """A mapping keyed by exactly the header's agents, put in the header's order (checked before its values)."""
    if not isinstance(value, Mapping):
        return value
    if set(value) != set(agents := _agents(info)):
        unknown, missing = sorted(set(value) - set(agents)), sorted(set(agents) - set(value))
        raise ValueError(f"has unknown agents {unknown} and lacks {missing}; the header's agents are {agents}")
    return {a: value[a] for a in agents}


def _distinct(names: list[str]) -> list[str]:
    if len(set(names)) != len(names):
        raise ValueError(f"must be distinct, got {names}")
    return names


def _iso_time(text: str) -> str:
    try:
        datetime.fromisoformat(text.replace("Z", "+00:00"))
    except ValueError:
        raise ValueError(f"must be an ISO-8601 time, got {text!r}") from None
    return text


class _Coordinates(BaseModel):
    """A JSON array ``[row, col, ...]`` read into named fields, so that an error names the coordinate."""

    @model_validator(mode="before")
    @classmethod
    def _from_array(cls, value: Any) -> Any:
        names = tuple(cls.model_fields)
        if isinstance(value, list | tuple) and len(value) == len(names):
            return dict(zip(names, value, strict=True))
        raise PydanticCustomError("coordinates", "must be [{names}]", {"names": ", ".join(names)})

    @model_serializer
    def as_list(self) -> list[int]:
        return list(self.__dict__.values())


class Cell(_Coordinates):
    row: Index
    col: Index


class Pose(_Coordinates):
    row: Index
    col: Index
    heading: Annotated[StrictInt, Field(ge=0, lt=N_HEADINGS)]


class MapRef(BaseModel):
    name: StrictStr
    hash: StrictStr


class HeaderRecord(BaseModel):
    """Line 1 (its ``type`` and ``format`` are checked first, to tell a mirl log from another file)."""

    version: Annotated[StrictInt, Field(ge=1)]
    map: MapRef
    config: dict[str, Any]
    seed: StrictInt | None
    agents: Annotated[list[Name], Field(min_length=1), AfterValidator(_distinct)]
    visible_cells: list[Cell]  # L's vantage view (from S); with a moving view, sightings may lie outside it
    observability: Annotated[StrictFloat, Field(allow_inf_nan=False)] | None = None  # an int is taken too
    created: Annotated[StrictStr, AfterValidator(_iso_time)]


class Interaction(BaseModel):
    agents: Annotated[list[Name], Field(min_length=2), AfterValidator(_distinct)]
    profile: list[StrictStr]
    step: Index

    @model_validator(mode="after")
    def _agrees(self, info: ValidationInfo) -> Interaction:
        if not set(self.agents) <= set(_agents(info)) or len(self.profile) != len(self.agents):
            raise ValueError(
                f"must name agents of the header {_agents(info)} and one behaviour of each, "
                f"got agents {self.agents} and profile {self.profile}"
            )
        return self


class Truth(BaseModel):
    poses: Annotated[dict[str, Pose], BeforeValidator(_by_agent)]
    actions: Annotated[dict[str, Action], BeforeValidator(_by_agent)]
    executed: Annotated[dict[str, Action], BeforeValidator(_by_agent)]
    interaction: Interaction | None  # required in a file; the writer takes a missing one as None


class StepRecord(BaseModel):
    """A ``step`` line, validated with ``context={"agents": <the header's agents>}``."""

    t: Count
    subject: Pose
    seen: Annotated[dict[str, Pose | None], BeforeValidator(_by_agent)]
    truth: Truth | None = None


class EndRecord(BaseModel):
    t: Count
    outcome: Outcome
    info: dict[str, Any]


#: What is wrong, where pydantic's words would not do (they print 2**63 as 9223372036854776000).
_WORDS = {
    "model_type": "must be an object",
    "dict_type": "must be an object",
    "int_type": "must be an integer",
    "string_too_short": "must not be empty",
    "too_short": "must have at least {min_length} entries",
    "greater_than_equal": "must be >= {ge}",
    "less_than": "must be < {lt}",
}
M = TypeVar("M", bound=BaseModel)


def _field(loc: tuple[int | str, ...], record: str) -> str:
    """A pydantic location as ``truth.poses.patroller_0.heading`` or ``visible_cells[3].row``; () is ``record``."""
    return "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in loc).lstrip(".") or record


def validate_record(model: type[M], data: Any, record: str, agents: tuple[str, ...] = ()) -> M:
    """``data`` as a ``model``, or a ValueError ``<field> <what is wrong>, got <value>`` for its first error."""
    try:
        return model.model_validate(data, context={"agents": agents})
    except ValidationError as err:
        e = err.errors(include_url=False)[0]
    kind, loc = e["type"], e["loc"]
    if kind == "missing":
        raise ValueError(f"{_field(loc[:-1], record)} lacks {loc[-1]!r}")
    if kind == "value_error":
        raise ValueError(f"{_field(loc, record)} {e['ctx']['error']}")
    words = _WORDS[kind].format(**e.get("ctx", {})) if kind in _WORDS else e["msg"].replace("Input should", "must", 1)
    raise ValueError(f"{_field(loc, record)} {words[0].lower()}{words[1:]}, got {reprlib.repr(e['input'])}")


def _plain(value: Any) -> Any:
    """numpy scalars and arrays as numbers and lists, any mapping as an object, any other iterable as a list."""
    if isinstance(value, np.ndarray | np.generic):
        return value.tolist()
    if isinstance(value, Mapping):
        return dict(value)
    if isinstance(value, Iterable) and not isinstance(value, str | bytes):
        return list(value)
    raise TypeError(f"{type(value).__name__} is not JSON-serialisable")


def json_record(fields: dict[str, Any]) -> dict[str, Any]:
    """A record the writer was given, made plain JSON field by field: it then validates as the line read back
    would, and always serialises."""
    plain: dict[str, Any] = {}
    try:
        for key, value in fields.items():
            plain[key] = json.loads(json.dumps(value, allow_nan=False, default=_plain))
    except (TypeError, ValueError) as err:
        raise ValueError(f"{key} must hold only JSON values, no NaN or infinity ({err})") from None
    return plain


class RecordSequence:
    """The rules between records, kept alike by writer and reader: ``t`` counts 0, 1, 2, ...; either every
    step carries ``truth`` or none does; nothing follows the end, whose ``t`` is the last step's or one past it
    (the episode ended on the following transition)."""

    def __init__(self, agents: tuple[str, ...]) -> None:
        self.agents, self.n_steps, self.ended = agents, 0, False
        self.has_truth: bool | None = None

    def step(self, data: Any) -> StepRecord:
        if self.ended:
            raise ValueError("'step' record after the end record")
        step = validate_record(StepRecord, data, "step", self.agents)
        if step.t != self.n_steps:
            raise ValueError(f"'t' is {step.t}, expected {self.n_steps}")
        if self.has_truth is not None and self.has_truth != (step.truth is not None):
            does = "does" if self.has_truth else "does not"
            raise ValueError(f"every step must carry 'truth' or none may, and step 0 {does}")
        self.has_truth, self.n_steps = step.truth is not None, self.n_steps + 1
        return step

    def end(self, data: Any) -> EndRecord:
        if self.ended:
            raise ValueError("'end' record after the end record")
        end, first = validate_record(EndRecord, data, "end"), max(self.n_steps - 1, 0)
        if not first <= end.t <= self.n_steps:
            raise ValueError(f"end 't' is {end.t}, expected {first} or {self.n_steps} after {self.n_steps} steps")
        self.ended = True
        return end
