"""What the ``mirl`` commands print: each result as a short text summary or one JSON object.

Every function returns the text; the commands only print it.
"""

from __future__ import annotations

import json
import math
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
    lines.append(_bound(d))
    if d["lba"] is not None:
        per = ", ".join(f"{k} {v:.1%}" for k, v in d["lba"].items() if k != "joint")
        lines.append(f"  learned behaviour accuracy: joint {d['lba']['joint']:.1%} ({per})")
    if d.get("agreement"):
        per = ", ".join(f"{k} {v:.1%}" for k, v in d["agreement"].items())
        lines.append(f"  policy agreement over poses: {per}")
    if d.get("accuracy_states"):
        lines.append(_accuracy_note(d["accuracy_states"]))
    lines.append(_equilibrium(d))
    if d.get("weights"):
        lines += _weights(d["weights"], d["true_weights"])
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


def _bound(d: dict[str, Any]) -> str:
    """The bound beside L's arrival, both as times t of the episode (t = 0 at its start,
    the observation included)."""
    if not d["bound"]:
        return "  bound: no undetected route exists in this episode (not even the clairvoyant reaches the goal)"
    wait, after = d["observe_steps"], d.get("bound_steps_after_observation")
    if wait == 0:
        best = f"the clairvoyant arrives undetected at t={d['bound_steps']}"
    elif after is None:
        best = (
            f"the clairvoyant, waiting out the same {wait} observation steps, finds no undetected route "
            f"(leaving at once, it arrives undetected at t={d['bound_steps']})"
        )
    else:
        best = (
            f"the clairvoyant, waiting out the same {wait} observation steps, arrives undetected at t={after} "
            f"(at t={d['bound_steps']} leaving at once)"
        )
    ending = {"goal": "arrived", "detected": "was detected", "timeout": "ran out of time"}[d["outcome"]]
    return f"  bound (on the episode's clock, observation included): {best}; L {ending} at t={d['steps']}"


def _accuracy_note(states: dict[str, int]) -> str:
    """One line on how the two accuracies differ (:mod:`mirl_learn.learners.metrics`)."""
    poses, pairs = states["poses"], states["interaction_states"]
    if not pairs:
        return f"    (both count the same {poses} poses per patroller: this world has no interaction states)"
    return (
        f"    (they differ: behaviour accuracy, the paper's metric, is the share of a patroller's {poses} poses and "
        f"{pairs} interaction states where the learned model picks the true action, the learned equilibrium's first "
        f"action at an interaction state (a method without interactions: its policy's); policy agreement is that "
        f"share over the {poses} poses alone)"
    )


def _equilibrium(d: dict[str, Any]) -> str:
    true = d.get("true_equilibrium")
    if true is None:
        return "  equilibrium: this world has no interactions"
    named = "/".join(true)
    if d.get("equilibrium_correct") is None:
        why = "reports no learned model" if d["lba"] is None else "models no interactions"
        return f"  equilibrium: true {named}; {d['method']} {why}"
    learned, n = "/".join(d["equilibrium"]), d["equilibrium_candidates"]
    verdict = "right" if d["equilibrium_correct"] else "wrong"
    return (
        f"  equilibrium: learned {learned}, true {named} ({verdict}; the {n} candidates' weights have entropy "
        f"{d['equilibrium_entropy']:.2f} nats, uniform ones {math.log(n):.2f})"
    )


def _weights(learned: dict[str, dict[str, float]], true: dict[str, dict[str, float]]) -> list[str]:
    """A table of the learned beside the true reward weights, a row per feature."""
    agents = list(learned)
    features = list(next(iter(learned.values())))
    width = max(len("feature"), *map(len, features))
    head = "".join(f"  {a + ' learned':>20} {'true':>7}" for a in agents)
    rows = [
        f"    {f:<{width}}" + "".join(f"  {learned[a][f]:>+20.3f} {true[a][f]:>+7.3f}" for a in agents)
        for f in features
    ]
    return [
        "  reward weights, learned beside true (each patroller's vector scaled to unit Euclidean norm: "
        "IRL identifies a reward only up to a positive scale):",
        f"    {'feature':<{width}}{head}",
        *rows,
    ]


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
