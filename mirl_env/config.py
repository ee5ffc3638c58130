"""Environment configs: YAML files validated into typed objects.

A config names the map and holds every number of the world (see DESIGN.md, "Domain
rules"): the patrollers' noise, discount, reward features, zones and true weights; the
interaction trigger and the world's true equilibrium; sensing; the subject's noise and
rewards. ``configs/hallway-v0.yaml`` is the commented example. Errors name the file and
the field (``configs/x.yaml: patrollers.agents.patroller_0.weights.moved: ...``).

Numbers are strict: integer fields take integers only (``true`` and ``2.0`` are refused),
float fields take finite numbers only (``.nan``, ``.inf`` and booleans are refused), and a
key given twice in a YAML mapping is an error naming both lines. What a config argument
means, a shipped name or a path, is in :func:`load_config`.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from mirl_env.constants import Action
from mirl_env.errors import ConfigError, UnknownOptionError
from mirl_env.files import read_yaml_mapping
from mirl_env.interaction import MACROS, MAX_MACRO_LENGTH, STRATEGIES, is_pure_equilibrium
from mirl_env.maps import config_dir, is_shipped_name, map_path
from mirl_env.names import ALIASES, explicit_name

__all__ = [
    "MAX_CONFIG_BYTES",
    "MAX_EXTENDS",
    "ConfigError",
    "EnvConfig",
    "InteractionConfig",
    "PatrollerAgent",
    "PatrollersConfig",
    "SensingConfig",
    "SubjectConfig",
    "UnknownOptionError",
    "load_config",
]

FEATURE_KINDS = ("moved", "turn_around", "enter_room", "in_room", "leave_room")
#: The zone every cell belongs to when it lies in no named zone.
OTHER_ZONE = "other"
#: The largest config file read (a config is a few kilobytes).
MAX_CONFIG_BYTES = 1_000_000
#: The most configs one ``extends`` chain may hold, the config itself included (the shipped
#: configs need at most three).
MAX_EXTENDS = 32


#: An integer field: integers only (pydantic's lax mode would take ``true`` as 1 and ``2.0`` as 2).
Int = Annotated[int, Field(strict=True)]
#: A float field: a finite int or float (no NaN, no infinity, no boolean, no string).
Float = Annotated[float, Field(strict=True, allow_inf_nan=False)]
#: A boolean field: ``true`` or ``false`` only (not 1, not ``"yes"``).
Bool = Annotated[bool, Field(strict=True)]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class PatrollerAgent(_Strict):
    """One patroller: its true reward weights (feature name -> weight) and optional start."""

    weights: dict[str, Float]
    #: (row, col, heading) to start from; by default a uniformly random hallway pose.
    start: tuple[Int, Int, Int] | None = None


class NoiseConfig(_Strict):
    """An action-noise model: the intended action with probability ``success``, else the
    ``failure`` mode: ``uniform`` (one of the other four actions) or ``stall`` (STOP)."""

    success: Float = Field(0.67, ge=0.0, le=1.0)
    failure: Literal["uniform", "stall"] = "uniform"


class PatrollersConfig(_Strict):
    """The patrollers' MDP: noise, discount, features, zones and each agent's true weights."""

    #: The world's *execution* noise: probability that an intended action happens...
    success: Float = Field(0.67, ge=0.0, le=1.0)
    #: ...and what a failed action does: ``uniform``, one of the other four actions (the
    #: paper's transition model: v0), or ``stall``, a STOP (v1: cyclic patrols that pause).
    failure: Literal["uniform", "stall"] = "uniform"
    #: L's *model* of the patrollers' noise, which its learner, projection and planner use;
    #: null (default): the world's own execution noise (the paper assumes it known).
    model: NoiseConfig | None = None
    #: Discount of the patrollers' own MDP, solved by value iteration for their true policies.
    discount: Float = Field(0.95, gt=0.0, lt=1.0)
    #: Map characters a patroller may stand on: hallway '.' and goals 'G' always, room floor
    #: 'r' unless left out (the hallway map keeps its patrollers out of L's room, as the
    #: paper's boyd2 patrol map has no rooms).
    cells: str = ".rG"

    @field_validator("cells")
    @classmethod
    def _cells(cls, v: str) -> str:
        if not set(v) <= {".", "r", "G"} or not {".", "G"} <= set(v):
            raise ValueError(f"cells must hold '.' and 'G' and may add 'r', got {v!r}")
        return v

    #: Named cell sets. Each entry is a cell ``[row, col]`` or a rectangle ``[r0, c0, r1, c1]`` (inclusive).
    zones: dict[str, list[list[Int]]] = Field(default_factory=dict)
    #: Reward features: ``moved``, ``turn_around@ZONE`` (ZONE a named zone or ``other``),
    #: ``enter_room``, ``in_room``, ``leave_room``.
    features: list[str]
    #: Agents by name, in order; their names become the env's agent names.
    agents: dict[str, PatrollerAgent]

    @field_validator("zones")
    @classmethod
    def _zones(cls, v: dict[str, list[list[int]]]) -> dict[str, list[list[int]]]:
        for name, entries in v.items():
            if name == OTHER_ZONE:
                raise ValueError(f"zone name {OTHER_ZONE!r} is reserved for cells in no named zone")
            for i, e in enumerate(entries):
                if len(e) not in (2, 4):
                    raise ValueError(f"zone {name!r} entry {i}: expected [row, col] or [r0, c0, r1, c1], got {e}")
        return v

    @field_validator("features")
    @classmethod
    def _features(cls, v: list[str]) -> list[str]:
        if not v:
            raise ValueError("at least one feature is needed")
        if len(set(v)) != len(v):
            raise ValueError(f"features repeat: {v}")
        for f in v:
            kind = f.split("@", 1)[0]
            if kind not in FEATURE_KINDS:
                raise ValueError(f"unknown feature {f!r}; known kinds: {', '.join(FEATURE_KINDS)}")
            if (kind == "turn_around") != ("@" in f):
                raise ValueError(f"feature {f!r}: only turn_around takes a zone, as turn_around@ZONE")
        return v

    @model_validator(mode="after")
    def _consistent(self) -> PatrollersConfig:
        for f in self.features:
            if "@" in f and (zone := f.split("@", 1)[1]) != OTHER_ZONE and zone not in self.zones:
                raise ValueError(f"feature {f!r} names zone {zone!r}, which is not in zones {sorted(self.zones)}")
        if not self.agents:
            raise ValueError("agents: at least one patroller is needed")
        for name, agent in self.agents.items():
            missing = [f for f in self.features if f not in agent.weights]
            extra = [k for k in agent.weights if k not in self.features]
            if missing or extra:
                raise ValueError(
                    f"agents.{name}.weights must give exactly the features; missing {missing}, unknown {extra}"
                )
        return self


class InteractionConfig(_Strict):
    """Corridor interactions (paper Sec. 3.2 and Table 1)."""

    enabled: Bool = True
    #: Largest distance in cells at which two facing patrollers interact.
    range: Int = Field(2, ge=1)
    #: The world's true profile (strategy of the first patroller, of the second): a pure
    #: equilibrium of Table 1. Default: the first stops, the second sidesteps past.
    equilibrium: tuple[str, str] = ("stop", "sidestep")
    #: Steps after an interaction during which the same pair does not interact again.
    cooldown: Int = Field(3, ge=0)
    #: Each strategy's macro as 1 to 3 action names (forward, stop, turn_left, turn_right,
    #: turn_around), e.g. ``{stop: [stop], sidestep: [forward, forward]}``; strategies left
    #: out keep Table 1's macros (``mirl_env.interaction.MACROS``). First actions must differ.
    macros: dict[str, tuple[str, ...]] = Field(default_factory=dict)

    @field_validator("macros")
    @classmethod
    def _macros(cls, v: dict[str, tuple[str, ...]]) -> dict[str, tuple[str, ...]]:
        names = [a.name.lower() for a in Action]
        for strategy, actions in v.items():
            if strategy not in STRATEGIES:
                raise ValueError(f"unknown strategy {strategy!r}; strategies: {', '.join(STRATEGIES)}")
            if not 1 <= len(actions) <= MAX_MACRO_LENGTH:
                raise ValueError(
                    f"the macro of {strategy!r} must have 1 to {MAX_MACRO_LENGTH} actions, got {len(actions)}"
                )
            for a in actions:
                if a not in names:
                    raise ValueError(f"unknown action {a!r} in the macro of {strategy!r}; actions: {', '.join(names)}")
        firsts: dict[str, str] = {}
        for strategy in STRATEGIES:
            first = v[strategy][0] if strategy in v else MACROS[strategy][0].name.lower()
            if first in firsts:
                raise ValueError(
                    f"the macros of {firsts[first]!r} and {strategy!r} both start with {first!r}: L could not tell them apart"
                )
            firsts[first] = strategy
        return v

    def macro_actions(self) -> dict[str, tuple[Action, ...]]:
        """Every strategy's macro as actions: Table 1's, with this config's replacements."""
        return {
            s: tuple(Action[a.upper()] for a in self.macros[s]) if s in self.macros else MACROS[s] for s in STRATEGIES
        }

    @field_validator("equilibrium")
    @classmethod
    def _eq(cls, v: tuple[str, str]) -> tuple[str, str]:
        for s in v:
            if s not in STRATEGIES:
                raise ValueError(f"unknown strategy {s!r}; strategies: {', '.join(STRATEGIES)}")
        if not is_pure_equilibrium(v):
            raise ValueError(f"{list(v)} is not a pure equilibrium of the corridor game (Table 1)")
        return v


class SensingConfig(_Strict):
    """What L sees and how patrollers detect L."""

    #: Degree of observability in [0, 1] (fraction of patrolled cells visible), or null for
    #: line of sight from S.
    observability: Float | None = Field(None, ge=0.0, le=1.0)
    #: A patroller detects L within this Euclidean distance in cells...
    detection_radius: Float = Field(3.0, ge=0.0)
    #: ...inside this forward field of view (degrees), with a clear line of sight.
    fov_degrees: Float = Field(90.0, gt=0.0, le=360.0)
    #: Whether L's view moves with it (the v2 worlds): off S's cell, L sees patrollers on the
    #: cells in line of sight from its own cell (every cell at observability 1); on S's cell,
    #: the vantage view of ``observability``. False (v0, v1): always the vantage view. Left
    #: out of a config's dump while False, so the configs of v0 and v1 dump (and hash) as
    #: they did before the field existed.
    moving_view: Bool = Field(False, exclude_if=lambda v: v is False)


class SubjectConfig(_Strict):
    """The subject robot L."""

    #: Probability that L's intended action happens.
    success: Float = Field(0.95, ge=0.0, le=1.0)
    goal_reward: Float = 1.0
    detection_reward: Float = -1.0
    #: L's heading at S, as N/E/S/W; by default it faces the nearest hallway cell.
    start_heading: str | None = None
    #: The subject's agent name in the PettingZoo env (v1 configs: ``subject_0``, PettingZoo's
    #: naming convention; v0: ``subject``).
    name: str = Field("subject", pattern=r"^[A-Za-z][A-Za-z0-9_]*$")

    @field_validator("start_heading")
    @classmethod
    def _heading(cls, v: str | None) -> str | None:
        if v is not None and v not in ("N", "E", "S", "W"):
            raise ValueError(f"start_heading must be one of N, E, S, W, got {v!r}")
        return v


class EnvConfig(_Strict):
    """A whole world. ``EnvConfig.load("hallway-v2")`` reads ``configs/hallway-v2.yaml``."""

    name: str
    #: A shipped map name (configs/maps/NAME.txt) or a path, relative to the config file
    #: (see :func:`load_config`).
    map: str
    #: Episode time limit in steps (truncation).
    max_steps: Int = Field(400, ge=1)
    patrollers: PatrollersConfig
    interaction: InteractionConfig = InteractionConfig()
    sensing: SensingConfig = SensingConfig()
    subject: SubjectConfig = SubjectConfig()

    @property
    def agent_names(self) -> tuple[str, ...]:
        return tuple(self.patrollers.agents)

    @model_validator(mode="after")
    def _subject_name(self) -> EnvConfig:
        if self.subject.name in self.patrollers.agents:
            raise ValueError(f"subject.name {self.subject.name!r} is also a patroller's name")
        return self

    @classmethod
    def from_dict(cls, data: Any, *, source: str = "<dict>") -> EnvConfig:
        if not isinstance(data, dict):
            raise ConfigError(f"{source}: a config must be a mapping of fields, got {type(data).__name__}")
        try:
            return cls.model_validate(data)
        except ValidationError as exc:
            raise ConfigError(_format_errors(source, exc)) from None

    @classmethod
    def load(cls, name_or_path: str | Path) -> EnvConfig:
        return load_config(name_or_path)

    def with_overrides(self, **overrides: Any) -> EnvConfig:
        """A copy with fields replaced.

        Keys are top-level fields (``map``, ``max_steps``), ``section__field``
        (``sensing__detection_radius``), or the shortcuts ``observability``,
        ``interactions`` (bool) and ``equilibrium``. A key that names no field (or no
        section) raises :class:`UnknownOptionError`, a value the field refuses :class:`ConfigError`.
        """
        data = self.model_dump()
        shortcuts = {
            "observability": ("sensing", "observability"),
            "interactions": ("interaction", "enabled"),
            "equilibrium": ("interaction", "equilibrium"),
        }
        for key, value in overrides.items():
            if key in shortcuts:
                section, field = shortcuts[key]
                data[section][field] = value
            elif "__" in key:
                section, field = key.split("__", 1)
                part = getattr(self, section, None) if section in data else None
                if not isinstance(part, BaseModel):
                    raise UnknownOptionError(f"override {key!r}: no config section {section!r}")
                if field not in type(part).model_fields:
                    raise UnknownOptionError(
                        f"unknown override {key!r}: no config field {section}.{field}; "
                        f"{section} has {sorted(type(part).model_fields)}"
                    )
                data[section][field] = value
            elif key in data:
                data[key] = value
            else:
                allowed = sorted([*data, *shortcuts])
                raise UnknownOptionError(f"unknown override {key!r}; use one of {allowed} or section__field")
        return EnvConfig.from_dict(data, source=f"{self.name} with overrides {sorted(overrides)}")


def _format_errors(source: str, exc: ValidationError) -> str:
    lines = []
    for err in exc.errors():
        loc = ".".join(str(p) for p in err["loc"]) or "(top level)"
        lines.append(f"{source}: {loc}: {err['msg']}")
    return "\n".join(lines)


#: Suffixes that make a config argument a path (see :func:`load_config`).
CONFIG_SUFFIXES = (".yaml", ".yml")


def _config_path(name_or_path: str | os.PathLike[str], *, relative_to: Path | None = None) -> Path:
    """The YAML file of a config argument: a shipped name's ``configs/NAME.yaml`` (NAME explicit:
    :func:`explicit_name`), else the path (relative to ``relative_to``, if given)."""
    if is_shipped_name(name_or_path, CONFIG_SUFFIXES):
        name = explicit_name(str(name_or_path))
        shipped = config_dir() / f"{name}.yaml"
        if not shipped.is_file():
            names = sorted(p.stem for p in config_dir().glob("*.yaml"))
            here = (
                f"; to read the file {name!r} in the working directory, write ./{name}" if Path(name).exists() else ""
            )
            raise ConfigError(
                f"no shipped config {name!r} (shipped: {names}); a config file's path has a / or ends in .yaml{here}"
            )
        return shipped
    path = Path(name_or_path)
    if relative_to is not None and not path.is_absolute():
        path = relative_to / path
    if path.is_dir():
        raise ConfigError(f"{path}: a directory, not a config file")
    if not path.exists():  # a FIFO or a device exists: reading it says it is not a regular file
        stem = path.name.rsplit(".", 1)[0]
        shipped_too = (
            relative_to is None
            and str(name_or_path) == path.name
            and (stem in ALIASES or (config_dir() / f"{stem}.yaml").is_file())
        )
        hint = f" (the shipped config is named without the suffix: {stem})" if shipped_too else ""
        raise ConfigError(f"{path}: no such config file{hint}")
    return path


def _read_yaml(path: Path, chain: tuple[Path, ...] = ()) -> dict[str, Any]:
    """The config mapping in ``path``, with its ``extends`` chain (at most :data:`MAX_EXTENDS`
    configs) merged under it; a map path is made relative to the file that gives it."""
    if path.resolve() in chain:
        raise ConfigError(f"{path}: extends: a cycle ({' -> '.join(str(p) for p in (*chain, path.resolve()))})")
    if len(chain) >= MAX_EXTENDS:
        raise ConfigError(
            f"{chain[-1]}: extends: a chain of more than {MAX_EXTENDS} configs (mirl_env.config.MAX_EXTENDS), "
            f"starting at {chain[0]}"
        )
    data = read_yaml_mapping(path, what="a config", error=ConfigError, max_bytes=MAX_CONFIG_BYTES)
    map_ref = data.get("map")
    if isinstance(map_ref, str) and not is_shipped_name(map_ref, (".txt",)) and not Path(map_ref).is_absolute():
        data["map"] = str(path.parent / map_ref)
    base = data.pop("extends", None)
    if base is None:
        return data
    if not isinstance(base, str):
        raise ConfigError(f"{path}: extends: expected a config name or path, got {base!r}")
    try:
        base_path = _config_path(base, relative_to=path.parent)
    except ConfigError as exc:
        raise ConfigError(f"{path}: extends: {exc}") from None
    merged = _read_yaml(base_path, (*chain, path.resolve()))
    return _merge(merged, data)


def _merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    """``over`` on top of ``base``: mappings merge key by key, anything else replaces."""
    out = dict(base)
    for key, value in over.items():
        out[key] = _merge(out[key], value) if isinstance(value, dict) and isinstance(out.get(key), dict) else value
    return out


def load_config(name_or_path: str | os.PathLike[str]) -> EnvConfig:
    """Load a config by shipped name (``"hallway-v2"``, ``"office-v0"``) or from a YAML path.

    Names and paths, one rule whatever the working directory holds:

    * a ``str`` with no path separator and no ``.yaml`` / ``.yml`` suffix is a shipped
      name: ``"hallway-v1"`` is always ``configs/hallway-v1.yaml``, even beside a file or
      directory called ``hallway-v1`` (write ``./hallway-v1`` for that). A bare name is the
      current version: ``"hallway"`` is ``"hallway-v2"`` (:mod:`mirl_env.names`; the v0
      world is ``"hallway-v0"``), and the config it loads carries the explicit name;
    * anything else is a path: ``./hallway``, ``my/x.yaml``, ``x.yaml``, a :class:`pathlib.Path`.

    Maps follow the same rule with ``.txt`` (:func:`mirl_env.maps.is_shipped_name`): a
    config's ``map: hallway`` is the shipped map, ``map: copy.txt`` or ``map: ../maps/x``
    the file relative to the config's own file (not to the working directory), also when it
    comes from a config it extends. A missing config or map, or a directory in their place,
    is a :class:`ConfigError` naming the file (and both readings, for a name).

    A config may start from another with ``extends: NAME_OR_PATH`` (a shipped name, or a
    path relative to the config's file): its fields are merged over the base's, mappings
    key by key (``extends: hallway-v1`` then ``interaction: {equilibrium: [...]}`` changes
    only the equilibrium). A chain holds at most :data:`MAX_EXTENDS` configs; each must be a
    regular file of at most :data:`MAX_CONFIG_BYTES` bytes, nested at most
    :data:`mirl_env.files.MAX_DEPTH` levels deep (a ConfigError otherwise)."""
    path = _config_path(name_or_path)
    data = _read_yaml(path)
    cfg = EnvConfig.from_dict(data, source=str(path))
    try:
        map_path(cfg.map)
    except (FileNotFoundError, ValueError) as exc:
        raise ConfigError(f"{path}: map: {exc}") from None
    return cfg
