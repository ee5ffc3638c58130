"""A sweep spec: its factors, its validation (sizes, types, repeats, method options, and
the files it names) and its columns.

The configs a spec names are read as ``--config`` reads them (a word without ``/`` and
without ``.yaml`` is a shipped config, anything else a path); a bare shipped name is stored
as its explicit name (``hallway`` as ``hallway-v2``: :func:`mirl_env.names.explicit_name`),
so that the spec, its trials and its rows never depend on an alias. Paths, of configs and of
an ``rl`` model directory alike, are relative to the working directory the sweep runs in,
not to the spec's file. :func:`load_spec` loads every one of them, and each config's map,
before it returns (:func:`check_inputs`): a spec that names something unusable is a
SpecError, not a sweep of failed trials.
"""

from __future__ import annotations

import itertools
from pathlib import Path
from typing import Annotated, Any

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    StrictBool,
    StrictInt,
    StrictStr,
    TypeAdapter,
    ValidationError,
    field_validator,
    model_validator,
)

from mirl_env.config import ConfigError, EnvConfig
from mirl_env.files import read_yaml_mapping
from mirl_env.maps import GridMap, MapError, load_map
from mirl_env.names import explicit_name
from mirl_env.world import resolve_config
from mirl_learn.errors import SpecError, UsageError
from mirl_learn.experiments.results import (
    result_columns,
)
from mirl_learn.subject.methods import available_methods, get_method
from mirl_learn.subject.policy import SubjectSettings


def spec_columns(spec: SweepSpec) -> list[str]:
    """:func:`result_columns` of every agent of the spec's configs, in order of appearance (a
    config that does not load adds none; :func:`check_inputs` refuses such a spec)."""
    agents: dict[str, None] = {}
    for name in spec.factors.config:
        agents |= dict.fromkeys(_agents_of(name))
    return result_columns(list(agents))


def _agents_of(config: str) -> tuple[str, ...]:
    try:
        return resolve_config(config=config).agent_names
    except (ConfigError, OSError):
        return ()


#: The most trials one sweep may have: four times the paper's office sweep (24,000). A
#: spec's trials are listed in memory before any runs (about 0.5 kB each); split a larger
#: study into several specs.
MAX_TRIALS = 100_000
#: The largest sweep spec file read (a spec is a few hundred bytes).
MAX_SPEC_BYTES = 1_000_000

_Name = Annotated[StrictStr, Field(min_length=1, max_length=4096)]
_Count = Annotated[StrictInt, Field(ge=1, le=10**9)]
#: A count that may be 0 (``samples``: no screen, as the methods themselves accept).
_Whole = Annotated[StrictInt, Field(ge=0, le=10**9)]
_Seed = Annotated[StrictInt, Field(ge=0, le=2**63 - 1)]
_Positive = Annotated[float, Field(gt=0, allow_inf_nan=False)]
_Probability = Annotated[float, Field(ge=0, lt=1, allow_inf_nan=False)]
_Scalar = Annotated[
    StrictBool | StrictInt | Annotated[float, Field(allow_inf_nan=False, strict=True)] | _Name | None,
    Field(union_mode="left_to_right"),
]
#: The types of the shipped methods' options in a spec; another method's options are
#: checked by name against the method itself and must be scalars (a bool, number, string or null).
OPTION_TYPES: dict[str, dict[str, Any]] = {
    "mirl": {"max_evaluations": _Count, "search": _Name, "samples": _Whole, "seed": _Seed},
    "mirl-interaction": {
        "max_evaluations": _Count,
        "samples": _Whole,
        "rollouts_per_candidate": _Count,
        "seed": _Seed,
        "search": _Name,
        "weights": _Name,
    },
    "mirl-em": {
        "max_iter": _Count,
        "tol": _Positive,
        "l2": _Positive,
        "jump": _Probability,
        "m_iter": _Count,
        "samples": _Whole,
        "seed": _Seed,
        "noise": _Name,
    },
    "rl": {"model": _Name, "deterministic": StrictBool, "watch_learner": _Name | None},
}


def _no_repeats(values: list[Any]) -> list[Any]:
    seen: set[Any] = set()
    for v in values:
        if v in seen:
            raise ValueError(f"lists {v!r} more than once (each value gives its own trials)")
        seen.add(v)
    return values


def _no_bools(values: list[Any]) -> list[Any]:
    if any(isinstance(v, bool) for v in values):
        raise ValueError(f"expected numbers, got {values}")
    return values


class Factors(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    config: list[_Name] = Field(min_length=1)
    method: list[_Name] = Field(min_length=1)
    observability: list[float | None] = Field(min_length=1)
    observe_steps: list[StrictInt] = Field(min_length=1)
    #: Episode limits (observation included); null keeps each config's ``max_steps``.
    max_steps: list[StrictInt | None] = Field(default=[None], min_length=1)

    @field_validator("observability", mode="before")
    @classmethod
    def _numbers(cls, v: Any) -> Any:
        return _no_bools(v) if isinstance(v, list) else v

    @field_validator("config")
    @classmethod
    def _explicit(cls, v: list[str]) -> list[str]:
        return [explicit_name(name) for name in v]

    @field_validator("config", "method", "observability", "observe_steps", "max_steps")
    @classmethod
    def _distinct(cls, v: list[Any]) -> list[Any]:
        return _no_repeats(v)

    @field_validator("observability")
    @classmethod
    def _obs(cls, v: list[float | None]) -> list[float | None]:
        for x in v:
            if x is not None and not 0.0 <= x <= 1.0:
                raise ValueError(f"observability values must be in [0, 1] or null, got {x}")
        return v

    @field_validator("observe_steps")
    @classmethod
    def _steps(cls, v: list[int]) -> list[int]:
        if any(x < 0 or x > 10**7 for x in v):
            raise ValueError(f"observe_steps must be in [0, 10000000], got {v}")
        return v

    @field_validator("max_steps")
    @classmethod
    def _limits(cls, v: list[int | None]) -> list[int | None]:
        if any(x is not None and not 1 <= x <= 10**7 for x in v):
            raise ValueError(f"max_steps must be in [1, 10000000] or null, got {v}")
        return v


class Provenance(BaseModel):
    """What a resolved spec's rows were made from (:mod:`.provenance`): each config's and map's
    content hash by config name, and the code version (``mirl``, ``commit``). A record only:
    no trial reads it."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    configs: dict[_Name, dict[_Name, _Name]]
    code: dict[_Name, _Name | None]


class SweepSpec(BaseModel):
    """A validated sweep spec."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    name: Annotated[StrictStr, Field(min_length=1, max_length=200)]
    root_seed: _Seed = 0
    runs_per_point: Annotated[StrictInt, Field(ge=1)]
    factors: Factors
    #: Extra options per method (e.g. ``rl: {model: runs/rl/ppo}``), typed by :data:`OPTION_TYPES`.
    method_options: dict[str, dict[str, Any]] = Field(default_factory=dict)
    #: How every trial's subject proceeds: fields of :class:`~mirl_learn.subject.policy.SubjectSettings`
    #: but ``observe_steps`` (a factor), e.g. ``{planner: routes}`` or ``{threshold: 0.9}``.
    subject: dict[str, _Scalar] = Field(default_factory=dict)
    #: Written in a resolved spec (``spec.resolved.yaml``): what its rows were made from.
    provenance: Provenance | None = None

    @field_validator("subject")
    @classmethod
    def _subject(cls, v: dict[str, Any]) -> dict[str, Any]:
        try:
            SubjectSettings.from_options(0, v)
        except UsageError as exc:
            raise ValueError(str(exc)) from None
        return v

    @field_validator("factors")
    @classmethod
    def _methods(cls, v: Factors) -> Factors:
        unknown = [m for m in v.method if m not in available_methods()]
        if unknown:
            raise ValueError(f"unknown methods {unknown}; available: {available_methods()}")
        return v

    @field_validator("runs_per_point", mode="before")
    @classmethod
    def _whole(cls, v: Any) -> Any:
        if isinstance(v, bool) or not isinstance(v, int):
            raise ValueError(
                f"runs_per_point must be a whole number such as 200, got {v!r} (YAML reads 1e9 as text); "
                f"a sweep has at most {MAX_TRIALS:,} trials"
            )
        return v

    @field_validator("method_options", mode="before")
    @classmethod
    def _options_shape(cls, v: Any) -> Any:
        if isinstance(v, dict) and len(v) > 64:
            raise ValueError(f"options for {len(v)} methods; a sweep has at most 64")
        return v

    @model_validator(mode="after")
    def _check(self) -> SweepSpec:
        f = self.factors
        n = len(f.config) * len(f.method) * len(f.observability) * len(f.observe_steps) * len(f.max_steps)
        if n * self.runs_per_point > MAX_TRIALS:
            raise ValueError(
                f"runs_per_point {self.runs_per_point} x {n} points = {n * self.runs_per_point} trials; a sweep has at "
                f"most {MAX_TRIALS:,} (split it into several specs)"
            )
        for method in self.method_options:
            if method not in f.method:
                raise ValueError(f"method_options.{method}: not a method of this sweep (factors.method: {f.method})")
        for method in f.method:
            _check_options(method, self.method_options.get(method, {}))
        return self


def _check_options(method: str, options: dict[str, Any]) -> None:
    """ValueError unless ``options`` are ones ``method`` takes, of their types (and enough for it)."""
    if len(options) > 64:
        raise ValueError(f"method_options.{method}: {len(options)} options; a method takes at most 64")
    types = OPTION_TYPES.get(method)
    for key, value in options.items():
        kind: Any = _Scalar if types is None else types.get(key)
        if kind is None:
            raise ValueError(f"method_options.{method}: {method} has no option {key!r}; it takes {sorted(types or {})}")
        try:
            TypeAdapter(kind).validate_python(value)
        except ValidationError as exc:
            msg = exc.errors()[0]["msg"]
            raise ValueError(f"method_options.{method}.{key}: {msg} (got {type(value).__name__})") from None
    try:
        get_method(method, **options)  # the method's own check of the names (and e.g. rl's required model)
    except UsageError as exc:
        raise ValueError(f"method_options.{method}: {exc}") from None


def load_spec(path: str | Path) -> SweepSpec:
    """Read and validate a sweep spec, and the files it names (:func:`check_inputs`). Raises
    SpecError naming the file (and line or field), also for a spec that is not a regular file,
    is larger than :data:`MAX_SPEC_BYTES` or nests deeper than :data:`mirl_env.files.MAX_DEPTH`."""
    path = Path(path)
    if not path.exists():
        raise SpecError(f"{path}: no such sweep spec")
    if path.is_dir():
        raise SpecError(f"{path}: a directory, not a sweep spec")
    data = read_yaml_mapping(path, what="a sweep spec", error=SpecError, max_bytes=MAX_SPEC_BYTES)
    spec = _validate(data, str(path))
    check_inputs(spec, str(path))
    return spec


def check_inputs(spec: SweepSpec, where: str) -> None:
    """SpecError naming ``where`` (the spec's file) and the field unless everything the spec
    names can be used: every config loads, with its map, at every point of the factors
    (its observability and episode limit), and every method can run in each of those worlds
    (:meth:`~mirl_learn.subject.policy.SubjectPolicy.check_world`: e.g. ``rl``'s ``model`` is a
    directory written by ``mirl train-rl`` for that world). Reads the files; compiles no world."""
    f = spec.factors
    worlds: list[tuple[str, EnvConfig, GridMap]] = []
    for i, name in enumerate(f.config):
        field = f"factors.config[{i}] {name!r}"
        try:
            base = resolve_config(config=name)
        except (ConfigError, OSError) as exc:
            raise SpecError(f"{where}: {field}: {exc}") from None
        try:
            grid_map = load_map(base.map)
        except (MapError, OSError) as exc:
            raise SpecError(f"{where}: {field}: its map does not load: {exc}") from None
        for obs, limit in itertools.product(f.observability, f.max_steps):
            overrides = {k: v for k, v in (("observability", obs), ("max_steps", limit)) if v is not None}
            try:
                cfg = base.with_overrides(**overrides) if overrides else base
            except (ConfigError, ValueError) as exc:
                raise SpecError(f"{where}: {field} with {overrides}: {exc}") from None
            point = ", ".join([f"config {name!r}", *(f"{k} {v}" for k, v in overrides.items())])
            worlds.append((point, cfg, grid_map))
    for method in f.method:
        options = spec.method_options.get(method, {})
        policy = get_method(method, **options)  # its options were checked with the spec
        point = ""
        try:
            for point, cfg, grid_map in worlds:  # noqa: B007 - point names the world in the error
                policy.check_world(cfg, grid_map)
        except (UsageError, OSError) as exc:
            field = f"method_options.{method}" if options else f"factors.method {method!r}"
            raise SpecError(f"{where}: {field}: cannot run at {point}: {exc}") from None


def _validate(data: dict[str, Any], where: str) -> SweepSpec:
    try:
        return SweepSpec.model_validate(data)
    except ValidationError as exc:
        lines = []
        for e in exc.errors():
            loc = ".".join(str(p) for p in e["loc"] if not str(p).startswith("function-after"))
            msg = e["msg"].removeprefix("Value error, ")
            lines.append(f"{where}: {loc}: {msg}" if loc else f"{where}: {msg}")
        raise SpecError("; ".join(lines)) from None


def with_runs_per_point(spec: SweepSpec, runs: int) -> SweepSpec:
    """``spec`` with another ``runs_per_point`` (the first ``runs`` runs of each point: the same
    trials, ids and seeds), validated again (UsageError naming ``--runs-per-point``)."""
    try:
        return _validate({**spec.model_dump(mode="json"), "runs_per_point": runs}, "--runs-per-point")
    except SpecError as exc:
        raise UsageError(str(exc)) from None
