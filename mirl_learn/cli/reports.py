"""What the ``mirl`` commands print: each result as a short text summary or one JSON object.

Every function returns the text; the commands only print it.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from typing import Any

__all__ = ["demo", "fit", "frames", "penetrate", "plot", "record", "sweep", "train_rl"]


def _json(d: dict[str, Any]) -> str:
    return json.dumps(d)


def frames(ascii_frames: Sequence[str]) -> str:
    """Text frames, each headed ``--- t=N``."""
    return "\n".join(f"--- t={t}\n{frame}" for t, frame in enumerate(ascii_frames))


def demo(result: dict[str, Any], agents: Sequence[str], *, as_json: bool) -> str:
    """``mirl demo``: one episode in which L took the shortest path."""
    if as_json:
        return _json(result)
    seen = ", ".join(f"{a} {f:.0%}" for a, f in zip(agents, result["seen_fraction"], strict=True))
    lines = [
        f"mirl demo on {result['config']} (seed {result['seed']}): "
        f"L observed {result['observe_steps']} steps, then took the shortest path.",
        f"  outcome: {result['outcome']} after {result['steps']} steps",
        f"  interactions: {result['interactions']} ({result['interactions_seen']} seen by L); L saw {seen}",
        f"  log: {result['log']}",
    ]
    if result["gif"]:
        lines.append(f"  animation: {result['gif']}")
    return "\n".join(lines)


def record(written: int, skipped: int, steps: int, out: str) -> str:
    """``mirl record``: how many logs were written and how many were already complete."""
    return f"recorded {written} episode(s) of {steps} steps to {out} ({skipped} already complete)"


def penetrate(d: dict[str, Any], *, as_json: bool) -> str:
    """``mirl penetrate``: one trial (``TrialResult.as_dict()``)."""
    if as_json:
        return _json(d)
    obs = "line of sight" if d["observability"] is None else f"{d['observability']:.0%}"
    lines = [
        f"mirl penetrate: {d['method']} on {d['config']} (seed {d['seed']}, observability {obs}, "
        f"observed {d['observe_steps']} steps)"
    ]
    went = f"left S at t={d['go_time']}" if d["go_time"] is not None else "never found a safe start"
    lines.append(f"  outcome: {d['outcome'].upper()} after {d['steps']} steps; L {went} ({d['rounds']} fit(s))")
    if d["bound"]:
        lines.append(
            f"  bound: this episode admits an undetected route (the clairvoyant arrives at t={d['bound_steps']})"
        )
    else:
        lines.append("  bound: no undetected route exists in this episode (not even the clairvoyant reaches the goal)")
    if d["lba"] is not None:
        per = ", ".join(f"{k} {v:.1%}" for k, v in d["lba"].items() if k != "joint")
        lines.append(
            f"  learned behaviour accuracy: joint {d['lba']['joint']:.1%} ({per}); equilibrium {d['equilibrium']}"
        )
    if d.get("agreement"):
        per = ", ".join(f"{k} {v:.1%}" for k, v in d["agreement"].items())
        named = {True: "the true one", False: "not the true one", None: "none modelled"}[d.get("equilibrium_correct")]
        lines.append(f"  policy agreement over poses: {per}; most weighted equilibrium: {named}")
    if d["prediction"]:
        ahead = ", ".join(f"+{k}: {d['prediction'][k]:.2f}" for k in (1, 5, 10, 20) if k < len(d["prediction"]))
        lines.append(f"  predicted probability of the patrollers' true cells, by steps ahead: {ahead}")
    t = d["timings"]
    lines.append(
        f"  time: learning {t['learn_s']:.2f} s, planning {t['plan_s']:.2f} s, whole trial {t['total_s']:.2f} s"
    )
    lines += [f"  note: {note}" for note in d["notes"]]
    lines.append(f"  log: {d['log']}")
    if d["gif"]:
        lines.append(f"  animation: {d['gif']}")
    return "\n".join(lines)


def fit(out: dict[str, Any], equilibria: Sequence[tuple[str, str]], *, as_json: bool) -> str:
    """``mirl fit``: the learned weights, equilibrium and accuracy."""
    if as_json:
        return _json(out)
    lines = [
        f"mirl fit: {out['method']} on {len(out['logs'])} log(s), {out['steps']} steps, pairs {out['pairs']}, "
        f"{out['interactions_seen']} interaction(s) seen"
    ]
    for agent, w in (out["weights"] or {}).items():
        lines.append(f"  {agent}: " + ", ".join(f"{k} {v:+.3f}" for k, v in w.items()))
    if out["equilibrium"]:
        cands = ", ".join(f"{'/'.join(e)} {w:.2f}" for e, w in zip(equilibria, out["equilibrium_weights"], strict=True))
        lines.append(f"  equilibrium: {'/'.join(out['equilibrium'])} (candidates: {cands})")
    if out["lba"] is not None:
        lines.append(
            "  learned behaviour accuracy (ground truth in the logs): "
            + ", ".join(f"{k} {v:.1%}" for k, v in out["lba"].items())
        )
    else:
        lines.append("  no ground truth in the logs: accuracy not computed")
    lines.append(f"  time: {out['seconds']:.2f} s")
    lines += [f"  note: {note}" for note in out["notes"]]
    return "\n".join(lines)


def sweep(name: str, counts: dict[str, int], out: str) -> str:
    """``mirl sweep``: the trials run now, already done, done meanwhile by other processes, failed."""
    others = f"{counts['by_others']} by other processes meanwhile, " if counts.get("by_others") else ""
    return (
        f"sweep {name}: {counts['ran']} trial(s) run now, {counts['already_done']} already in {out}, {others}"
        f"{counts['failed']} failed, of {counts['total']} ({counts['seconds']} s)"
    )


def plot(summary: str, n_files: int, directory: str) -> str:
    """``mirl plot``: the summary table and what was written."""
    return f"{summary}\nwrote {n_files} file(s) to {directory}"


def train_rl(d: dict[str, Any], evaluation_summary: str | None, *, as_json: bool) -> str:
    """``mirl train-rl``: where the model, its options and its logs went, and the evaluation."""
    if as_json:
        return _json({"out": d["out"], "seconds": round(d["seconds"], 2), "evaluation": d["evaluation"]})
    at = "line of sight" if d["observability"] is None else f"observability {d['observability']:g}"
    lines = [
        f"mirl train-rl: {d['algo']} on {d['env']} at {at} (seed {d['seed']}), "
        f"{d['timesteps']} steps in {d['seconds']:.1f} s",
        f"  model: {d['model']}",
        f"  env options: {d['env_json']}",
    ]
    if d["tensorboard"]:
        lines.append(f"  TensorBoard logs: {d['tensorboard']} (tensorboard --logdir {d['tensorboard']})")
    if evaluation_summary is not None:
        lines.append(f"  evaluation: {evaluation_summary}")
    return "\n".join(lines)
