"""Model directories are untrusted: every way a crafted ``model.zip`` could make mirl load
something other than what it checked is refused, and no payload runs.

Each crafted archive carries a pickle that, if anything unpickled it, would write a marker
file; every test asserts the marker does not exist afterwards. The first test shows the
payload is live: a plain stable-baselines3 load of the same file runs it.
"""

from __future__ import annotations

import base64
import contextlib
import io
import json
import pickle
import struct
import zipfile
from collections.abc import Callable
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import mirl_env  # noqa: F401  (registers the ids)
from mirl_learn.cli import main
from mirl_learn.errors import UsageError

HALLWAY = "mirl/Penetrate-Hallway-v0"
OBS = 0.5


class _Payload:
    """Unpickling this runs code: it writes ``marker``."""

    def __init__(self, marker: Path):
        self.marker = marker

    def __reduce__(self) -> tuple:
        return (exec, (f"open({str(self.marker)!r}, 'w').write('code ran')",))


@pytest.fixture(scope="module")
def clean_model(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict[str, bytes], dict]:
    """The members of an untrained PPO's model.zip, and the env.json of a training run for it."""
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import PPO

    from mirl_learn.bridges.rl.artifacts import ENV_JSON_FORMAT, identity

    env = gym.make(HALLWAY, observability=OBS)
    path = tmp_path_factory.mktemp("clean") / "model.zip"
    PPO("MlpPolicy", env, n_steps=64, device="cpu").save(path)
    with zipfile.ZipFile(path) as z:
        members = {name: z.read(name) for name in z.namelist()}
    meta = {"format": ENV_JSON_FORMAT, "env_id": HALLWAY, "env_kwargs": {"observability": OBS}, "algo": "ppo"}
    return members, meta | identity(env.unwrapped.model)  # type: ignore[attr-defined]


def _zip(entries: list[tuple[str, bytes]]) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        for name, content in entries:
            z.writestr(name, content)
    return buf.getvalue()


def _poisoned_data(data: bytes, marker: Path, entry: str = "policy_class") -> bytes:
    """``data`` (a model's JSON) with ``entry`` made a cloudpickle entry that writes ``marker``."""
    loaded = json.loads(data)
    payload = base64.b64encode(pickle.dumps(_Payload(marker))).decode()
    loaded[entry] = {":type:": "<class 'abc.ABCMeta'>", ":serialized:": payload}
    return json.dumps(loaded).encode()


def _write(tmp_path: Path, meta: dict, archive: bytes) -> Path:
    out = tmp_path / "model"
    out.mkdir(exist_ok=True)
    (out / "model.zip").write_bytes(archive)
    (out / "env.json").write_text(json.dumps(meta))
    return out


def _load(out: Path) -> object:
    from mirl_learn.bridges.rl import load_rl

    return load_rl(out, gym.make(HALLWAY, observability=OBS))


def _repeated_data(members: dict[str, bytes], marker: Path) -> bytes:
    """The reported exploit: a clean ``data`` first, a second ``data`` (SB3 reads the last) poisoned."""
    clean = list(members.items())
    with pytest.warns(UserWarning, match="Duplicate name"):
        return _zip([*clean, ("data", _poisoned_data(members["data"], marker, "surprise"))])


def test_the_repeated_member_exploit_is_live_under_a_plain_sb3_load(clean_model, tmp_path: Path) -> None:
    from stable_baselines3 import PPO

    members, _ = clean_model
    marker = tmp_path / "marker"
    path = tmp_path / "model.zip"
    path.write_bytes(_repeated_data(members, marker))
    with contextlib.suppress(Exception):  # whatever fails after the payload ran does not matter
        PPO.load(path, device="cpu")
    assert marker.read_text() == "code ran", "the crafted file should run code under a plain SB3 load"


def _appended(members: dict[str, bytes], marker: Path) -> bytes:
    """A clean archive with a second, poisoned one appended (zip readers take the last)."""
    poisoned = {**members, "data": _poisoned_data(members["data"], marker, "surprise")}
    return _zip(list(members.items())) + _zip(list(poisoned.items()))


def _prepended(members: dict[str, bytes], marker: Path) -> bytes:
    """Bytes before the archive (zipfile still reads it, offsets shifted)."""
    return b"#!/bin/sh\n" + _zip(list(members.items()))


def _commented(members: dict[str, bytes], marker: Path) -> bytes:
    """A poisoned archive hidden in the zip comment of a clean one."""
    poisoned = _zip([("data", _poisoned_data(members["data"], marker, "surprise"))])
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        for name, content in members.items():
            z.writestr(name, content)
        z.comment = poisoned[:60000]
    return buf.getvalue()


def _renamed(name: str) -> Callable[[dict[str, bytes], Path], bytes]:
    def make(members: dict[str, bytes], marker: Path) -> bytes:
        return _zip([*members.items(), (name, _poisoned_data(members["data"], marker, "surprise"))])

    make.__name__ = f"member {name!r}"
    return make


def _header_mismatch(members: dict[str, bytes], marker: Path) -> bytes:
    """A poisoned member whose own header says ``datx`` while the central directory lists it as ``data``."""
    others = [(n, c) for n, c in members.items() if n != "data"]
    raw = bytearray(_zip([("datx", _poisoned_data(members["data"], marker, "surprise")), *others]))
    central = struct.unpack_from("<I", raw, len(raw) - 22 + 16)[0]  # the end record's central-directory offset
    at = raw.index(b"datx", central)
    raw[at : at + 4] = b"data"
    return bytes(raw)


def _encrypted(members: dict[str, bytes], marker: Path) -> bytes:
    """A member whose flags say it is encrypted (the central directory's general-purpose bit 0)."""
    raw = bytearray(_zip(list(members.items())))
    at = struct.unpack_from("<I", raw, len(raw) - 22 + 16)[0]  # the first central-directory entry
    assert raw[at : at + 4] == b"PK\x01\x02"
    flags = struct.unpack_from("<H", raw, at + 8)[0]
    struct.pack_into("<H", raw, at + 8, flags | 0x1)
    return bytes(raw)


def _pth_payload(members: dict[str, bytes], marker: Path) -> bytes:
    """``policy.pth`` replaced by a plain pickle that runs code (torch's weights-only loader refuses it)."""
    import torch

    buf = io.BytesIO()
    torch.save({"weights": _Payload(marker)}, buf)
    return _zip([*((n, c) for n, c in members.items() if n != "policy.pth"), ("policy.pth", buf.getvalue())])


CRAFTED = [
    pytest.param(_repeated_data, "appear more than once", id="repeated-data"),
    pytest.param(_appended, "before its first member|more than once|not a readable zip", id="appended-archive"),
    pytest.param(_prepended, "before its first member", id="prepended-bytes"),
    pytest.param(_commented, "not a readable zip file|comment", id="archive-in-comment"),
    pytest.param(_renamed("./data"), "unexpected members", id="dot-slash-data"),
    pytest.param(_renamed("Data"), "unexpected members", id="capital-data"),
    pytest.param(_renamed("data/"), "unexpected members", id="data-directory"),
    pytest.param(_renamed("evil.pth"), "unexpected members", id="unknown-pth"),
    pytest.param(_header_mismatch, "more than once|not a readable zip|differ", id="header-name-mismatch"),
    pytest.param(_encrypted, "encrypted", id="encrypted-flag"),
    pytest.param(_pth_payload, "not a ppo model", id="pickle-in-weights"),
]


@pytest.mark.parametrize(("craft", "message"), CRAFTED)
def test_a_crafted_archive_is_refused_and_runs_nothing(clean_model, tmp_path: Path, craft, message: str) -> None:
    members, meta = clean_model
    marker = tmp_path / "marker"
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # zipfile warns of duplicate names while writing them
        archive = craft(members, marker)
    out = _write(tmp_path, meta, archive)
    with pytest.raises(UsageError, match=message):
        _load(out)
    assert not marker.exists(), "a payload ran"


@pytest.mark.parametrize(("craft", "message"), CRAFTED[:4])
def test_the_cli_refuses_a_crafted_model_in_one_line(
    clean_model, tmp_path: Path, capsys: pytest.CaptureFixture[str], craft, message: str
) -> None:
    members, meta = clean_model
    marker = tmp_path / "marker"
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        out = _write(tmp_path, meta, craft(members, marker))
    argv = ["penetrate", "--config", "hallway-v0", "--method", "rl", "--model", str(out), "--observability", str(OBS)]
    code = main([*argv, "--observe-steps", "5", "--out", str(tmp_path / "run"), "--no-gif"])
    err = capsys.readouterr().err
    assert code == 2, err
    assert len([line for line in err.splitlines() if line.startswith("mirl ")]) == 1, err
    assert not marker.exists(), "a payload ran"


def test_a_clean_model_still_loads_and_acts(clean_model, tmp_path: Path) -> None:
    members, meta = clean_model
    out = _write(tmp_path, meta, _zip(list(members.items())))
    model = _load(out)
    action, _ = model.predict(np.zeros(25, dtype=np.float32), deterministic=True)  # type: ignore[attr-defined]
    assert 0 <= int(action) < 5


def test_the_committed_models_load(tmp_path: Path) -> None:
    """Every model shipped under docs/results reads through the strict archive reader."""
    pytest.importorskip("stable_baselines3")
    from mirl_learn.bridges.rl.artifacts import read_archive

    root = Path(__file__).resolve().parents[1] / "docs" / "results"
    zips = sorted(root.rglob("model.zip"))
    assert zips, "no committed models found"
    for path in zips:
        members = read_archive(path)
        assert {"data", "policy.pth"} <= set(members), path


def test_a_model_path_that_is_not_a_regular_file_is_refused(tmp_path: Path) -> None:
    from mirl_learn.bridges.rl.artifacts import read_archive

    (tmp_path / "model.zip").mkdir()
    with pytest.raises(UsageError, match="not a regular file"):
        read_archive(tmp_path / "model.zip")


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"wrappers": 5}, "wrappers must be null or an object"),
        ({"wrappers": {"stack": 3}}, "wrappers.stack must be null or an object"),
        ({"wrappers": {"stack": {"frames": "8"}}}, "wrappers.stack.frames must be an integer"),
        ({"wrappers": {"watch": {"horizon": None, "depth": 2}}}, "wrappers.watch.horizon"),
        ({"env_kwargs": [1]}, "env_kwargs must be an object"),
        ({"algo": "a2c"}, "algo must be one of"),
        ({"max_steps": True}, "max_steps must be a positive integer"),
        ({"observability": "all"}, "observability must be null or a number"),
        ({"env_id": "CartPole-v1"}, "env_id: not one of mirl's Gymnasium ids"),
        ({"env_id": 7}, "env_id must be a string"),
    ],
)
def test_a_tampered_env_json_is_one_clear_error(clean_model, tmp_path: Path, change: dict, message: str) -> None:
    members, meta = clean_model
    out = _write(tmp_path, {**meta, **change}, _zip(list(members.items())))
    with pytest.raises(UsageError, match=message):
        _load(out)


def test_an_env_id_that_names_another_world_than_env_json_is_refused(clean_model, tmp_path: Path) -> None:
    """env.json's identity says the hallway; an env id edited to the office must not be made silently."""
    from mirl_learn.bridges.rl import make_eval_env

    members, meta = clean_model
    out = _write(tmp_path, {**meta, "env_id": "mirl/Penetrate-Office-v0"}, _zip(list(members.items())))
    with pytest.raises(UsageError, match="was trained on map 'hallway'"):
        make_eval_env(out)
    out = _write(tmp_path, meta, _zip(list(members.items())))
    assert make_eval_env(out).unwrapped.model.grid_map.name == "hallway"  # type: ignore[attr-defined]
