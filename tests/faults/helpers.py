"""Builders the fault cases share (imported by their ``setup`` code as ``fault_helpers``)."""

from __future__ import annotations

import base64
import io
import json
import pickle
import zipfile
from pathlib import Path

ENV_ID = "mirl/Penetrate-Hallway-v2"
OBSERVABILITY = 0.5


class Payload:
    """Unpickling this runs code: it writes ``marker`` (the corpus's sign that a payload ran)."""

    def __init__(self, marker: str):
        self.marker = marker

    def __reduce__(self) -> tuple:
        return (exec, (f"open({self.marker!r}, 'w').write('code ran')",))


def _zip(entries: list[tuple[str, bytes]]) -> bytes:
    import warnings

    buf = io.BytesIO()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # zipfile warns of the repeated names some cases need
        with zipfile.ZipFile(buf, "w") as z:
            for name, content in entries:
                z.writestr(name, content)
    return buf.getvalue()


def model_dir(out: str, marker: str, kind: str = "clean", **meta_changes: object) -> Path:
    """A training directory of an untrained PPO on the v2 hallway at observability 0.5.

    ``kind``: clean; repeated-data (a second ``data`` member carrying a payload, which
    zipfile and SB3 read); prepended (bytes before the archive); dot-slash (the payload
    under ``./data``). ``meta_changes`` overwrite env.json's fields.
    """
    import gymnasium as gym
    from stable_baselines3 import PPO

    import mirl_env  # noqa: F401
    from mirl_learn.bridges.rl.artifacts import ENV_JSON_FORMAT, identity

    env = gym.make(ENV_ID, observability=OBSERVABILITY)
    buf = io.BytesIO()
    PPO("MlpPolicy", env, n_steps=64, device="cpu").save(buf)
    with zipfile.ZipFile(io.BytesIO(buf.getvalue())) as z:
        members = [(n, z.read(n)) for n in z.namelist()]
    data = json.loads(dict(members)["data"])
    data["surprise"] = {":serialized:": base64.b64encode(pickle.dumps(Payload(marker))).decode()}
    poisoned = json.dumps(data).encode()
    archive = {
        "clean": lambda: _zip(members),
        "repeated-data": lambda: _zip([*members, ("data", poisoned)]),
        "prepended": lambda: b"junk" + _zip(members),
        "dot-slash": lambda: _zip([*members, ("./data", poisoned)]),
    }[kind]()
    path = Path(out)
    path.mkdir(parents=True, exist_ok=True)
    (path / "model.zip").write_bytes(archive)
    meta = {"format": ENV_JSON_FORMAT, "env_id": ENV_ID, "env_kwargs": {"observability": OBSERVABILITY}, "algo": "ppo"}
    meta |= identity(env.unwrapped.model) | meta_changes  # type: ignore[attr-defined]
    (path / "env.json").write_text(json.dumps(meta))
    return path
