"""What a sweep's rows are made from: its identity, kept in the store, and its resolved spec,
written beside the store as ``DIR/spec.resolved.yaml``.

A spec leaves most things to the defaults of the code that runs it: the subject's settings
(the planner, the go threshold, ...) and each method's options. The resolved spec
(:func:`resolve_spec`) is the same spec with all of them written out: every factor, every
:class:`~mirl_learn.subject.policy.SubjectSettings` field but ``observe_steps`` (a factor)
under ``subject``, every method under ``method_options`` with each of its options
(:meth:`~mirl_learn.subject.policy.SubjectPolicy.option_defaults` filled in), and a
``provenance`` record of each config's and map's content hash and the code version (mirl's
version and git commit). It is an ordinary spec: ``mirl sweep DIR/spec.resolved.yaml --out
OTHER`` runs the same trials (ids and seeds) with the same settings, whatever the defaults
have become since; :func:`provenance_differences` names what has changed since it was made
(a config's content, the code), for which the rows may differ.
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib.metadata
import json
from pathlib import Path
from typing import Any

import yaml

from mirl_env.config import ConfigError
from mirl_env.files import atomic_open
from mirl_env.maps import MapError, load_map
from mirl_env.world import resolve_config
from mirl_learn.experiments.provenance import git_commit
from mirl_learn.experiments.sweep.spec import SweepSpec
from mirl_learn.subject.methods import get_method
from mirl_learn.subject.policy import SubjectSettings

__all__ = [
    "RESOLVED_SPEC",
    "code_version",
    "config_identity",
    "provenance_differences",
    "resolve_spec",
    "resolved_text",
    "sweep_identity",
    "write_resolved",
]

#: The resolved spec's file name in a sweep's directory.
RESOLVED_SPEC = "spec.resolved.yaml"


def code_version() -> dict[str, str | None]:
    """mirl's version and, when it runs from a git checkout, the commit."""
    try:
        version = importlib.metadata.version("mirl")
    except importlib.metadata.PackageNotFoundError:
        version = "unknown"
    return {"mirl": version, "commit": git_commit()}


def config_identity(name: str) -> dict[str, str]:
    """A config's content hash (the validated config, its map reference left out) and its map's."""
    try:
        cfg = resolve_config(config=name)
    except (ConfigError, OSError) as exc:
        return {"error": str(exc)[:300]}
    dump = cfg.model_dump(mode="json", exclude={"map"})
    out = {"config_sha256": hashlib.sha256(json.dumps(dump, sort_keys=True).encode()).hexdigest()[:16]}
    try:
        out["map_hash"] = load_map(cfg.map).hash
    except (MapError, OSError) as exc:
        out["map_error"] = str(exc)[:300]
    return out


def sweep_identity(spec: SweepSpec) -> dict[str, Any]:
    """What a sweep's rows are made from: the spec (but ``runs_per_point``: more runs extend
    the same sweep; an empty ``subject`` is left out, as before it existed; a resolved spec's
    ``provenance`` is a record, not an input), each config's and map's content hash, and the
    code version."""
    left_out = {"runs_per_point", "provenance"} | (set() if spec.subject else {"subject"})
    return {
        "spec": spec.model_dump(mode="json", exclude=left_out),
        "configs": {name: config_identity(name) for name in spec.factors.config},
        "code": code_version(),
    }


def resolve_spec(spec: SweepSpec, identity: dict[str, Any] | None = None) -> SweepSpec:
    """``spec`` with every default written out (module doc); its ``provenance`` is the
    configs' hashes and the code version of ``identity`` (default: :func:`sweep_identity`
    now). A method's options are in the order of its ``option_names``."""
    ident = sweep_identity(spec) if identity is None else identity
    settings = dataclasses.asdict(SubjectSettings.from_options(0, spec.subject))
    del settings["observe_steps"]  # a factor
    options: dict[str, dict[str, Any]] = {}
    for method in spec.factors.method:
        given = spec.method_options.get(method, {})
        kind = type(get_method(method, **given))
        merged = {**kind.option_defaults(), **given}
        options[method] = {k: merged[k] for k in kind.option_names() if k in merged}
    data = spec.model_dump(mode="json", exclude={"provenance"})
    data |= {
        "method_options": options,
        "subject": settings,
        "provenance": {"configs": ident["configs"], "code": ident["code"]},
    }
    return SweepSpec.model_validate(data)


def resolved_text(resolved: SweepSpec) -> str:
    """The YAML of a resolved spec, with a comment saying what it is."""
    head = (
        "# This sweep's spec with every default written out (subject settings, method options) and\n"
        "# what its rows were made from (provenance). `mirl sweep THIS_FILE --out DIR` reruns it.\n"
    )
    return head + yaml.safe_dump(resolved.model_dump(mode="json"), sort_keys=False)


def write_resolved(resolved: SweepSpec, directory: Path) -> Path:
    """Write ``DIR/spec.resolved.yaml`` atomically (a reader sees the old file or the new,
    never part of one), unless it already holds exactly this; returns its path."""
    path = directory / RESOLVED_SPEC
    text = resolved_text(resolved)
    if not path.is_file() or path.read_text(encoding="utf-8") != text:
        with atomic_open(path) as fh:
            fh.write(text.encode())
    return path


def provenance_differences(spec: SweepSpec) -> list[str]:
    """What has changed since a resolved spec was made, for which its rows may differ now:
    each config's or map's content hash, mirl's version, the commit (an unknown commit, then
    or now, is not a difference). Empty for a spec without ``provenance``."""
    if spec.provenance is None:
        return []
    out = []
    for name, then in spec.provenance.configs.items():
        now = config_identity(name)
        for key in sorted(set(then) | set(now)):
            if then.get(key) != now.get(key):
                out.append(f"config {name!r} {key}: {then.get(key)} then, {now.get(key)} now")
    code = code_version()
    for key, then_value in spec.provenance.code.items():
        now_value = code.get(key)
        if then_value != now_value and not (key == "commit" and None in (then_value, now_value)):
            out.append(f"code {key}: {then_value} then, {now_value} now")
    return out
