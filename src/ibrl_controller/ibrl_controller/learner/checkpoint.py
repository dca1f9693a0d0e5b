"""Save / load the whole learner to one versioned .npz file, atomically.

Contents: instances (all used slots, so slot order and ties are preserved), the kd-tree snapshot,
Sigma (committed and pending), the input scaling, averaging bookkeeping, schedules' counters and
the numpy Generator state; plus JSON metadata (format version, config, problem spec). Writing
goes to a temporary file in the same directory, is fsync'ed and then os.replace'd over the
target, so a crash mid-save never destroys the previous file. A corrupt, truncated or
incompatible file raises CheckpointError (a ValueError) naming the file and the reason.
"""

from __future__ import annotations

import json
import os
import tempfile
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from .config import ConfigError, LearnerConfig

# (state_dim, action_low, action_high, config) -> a fresh learner to restore into; the agent
# passes its own class, so this module never imports the agent (no import cycle)
NewLearner = Callable[[int, list, list, LearnerConfig], Any]

FORMAT = "ibrl-learner"
FORMAT_VERSION = 1


class CheckpointError(ValueError):
    """The checkpoint file cannot be used (message: file and reason)."""


def _flatten(prefix: str, d: dict, out: dict, meta: dict) -> None:
    for k, v in d.items():
        key = f"{prefix}/{k}"
        if isinstance(v, np.ndarray):
            out[key] = v
        elif isinstance(v, bool | int | float | str) or v is None:
            meta[key] = v
        else:
            out[key] = np.asarray(v)


def _collect(prefix: str, arrays: dict, meta: dict) -> dict:
    p = prefix + "/"
    d = {k[len(p) :]: v for k, v in arrays.items() if k.startswith(p)}
    d.update({k[len(p) :]: v for k, v in meta.items() if k.startswith(p)})
    return d


def save_learner(agent, path: str | Path) -> None:
    """Write `agent` (an IBRLLearner) to `path`, atomically."""
    path = Path(path)
    q = agent.q
    problem = q.value_problem()
    if problem:  # such a file could never be loaded: keep the previous checkpoint instead
        raise CheckpointError(f"checkpoint {path}: not saved, the learner holds {problem}")
    arrays: dict[str, np.ndarray] = {}
    values: dict = {}
    _flatten("memory", q.memory.state_dict(), arrays, values)
    _flatten("index", q.index.state_dict(), arrays, values)
    _flatten("scaler", q.scaler.state_dict(), arrays, values)
    _flatten("metric", q.metric.state_dict(), arrays, values)
    _flatten("size_bound", q.size_bound.state_dict(), arrays, values)
    _flatten("relevance", agent.relevance.state_dict(), arrays, values)
    agent_state = agent.state_dict()  # its arrays go into the archive, the rest into meta
    agent_state["has_prev"] = agent_state["prev_x"] is not None
    agent_state["has_prev_action"] = agent_state["prev_action"] is not None
    for name in ("prev_x", "prev_action", "trace_ids", "trace_w", "trace_birth"):
        value = agent_state.pop(name)
        if value is not None:
            arrays[f"agent/{name}"] = value
    meta = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "config": agent.cfg.to_dict(),
        "spec": {
            "state_dim": q.state_dim,
            "action_low": q.action_low.tolist(),
            "action_high": q.action_high.tolist(),
            "scaling_mode": q.scaler.mode,
        },
        "agent": agent_state,
        "q": q.counters_state(),
        "values": values,
    }
    arrays["meta"] = np.array(json.dumps(meta, default=_json_default))

    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            np.savez(fh, **arrays)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    try:  # make the rename durable
        dfd = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(dfd)
        finally:
            os.close(dfd)
    except OSError:
        pass


def _json_default(o):
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.floating):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o)}")


def load_learner(path: str | Path, new_learner: NewLearner):
    """The learner saved at `path`, restored into ``new_learner(...)``'s fresh learner."""
    path = Path(path)

    def fail(reason: str) -> CheckpointError:
        return CheckpointError(f"checkpoint {path}: {reason}")

    if not path.is_file():
        raise fail("no such file")
    try:
        with np.load(path, allow_pickle=False) as npz:
            arrays = {k: npz[k] for k in npz.files}
    except (zipfile.BadZipFile, EOFError, OSError, ValueError, KeyError) as exc:
        raise fail(f"not a readable .npz archive (corrupt or truncated): {exc}") from None
    if "meta" not in arrays:
        raise fail("missing metadata (not an IBRL learner checkpoint)")
    try:
        meta = json.loads(str(arrays.pop("meta")))
    except (json.JSONDecodeError, TypeError) as exc:
        raise fail(f"metadata is not valid JSON: {exc}") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise fail("not an IBRL learner checkpoint (format field)")
    if meta.get("format_version") != FORMAT_VERSION:
        raise fail(
            f"format version {meta.get('format_version')!r} is not supported "
            f"(this code reads version {FORMAT_VERSION})"
        )
    try:
        cfg = LearnerConfig.from_dict(meta["config"])
        spec, ag = meta["spec"], meta["agent"]
        agent = new_learner(int(spec["state_dim"]), spec["action_low"], spec["action_high"], cfg)
        q = agent.q
        values = meta["values"]
        q.scaler.mode = spec["scaling_mode"]
        q.memory.load_state_dict(_collect("memory", arrays, values))
        q.scaler.load_state_dict(_collect("scaler", arrays, values))
        q.metric.load_state_dict(_collect("metric", arrays, values))
        q.refresh_projection()  # the loaded Sigma's, not the initial one's
        q.index.load_state_dict(_collect("index", arrays, values))
        q.size_bound.load_state_dict(_collect("size_bound", arrays, values))
        problem = q.value_problem()
        if problem:
            raise fail(f"the learner in it holds {problem}")
        relevance = _collect("relevance", arrays, values)
        if relevance:  # (absent from checkpoints written before relevance.py)
            agent.relevance.load_state_dict(relevance)
        q.load_counters_state(meta["q"])
        agent.load_state_dict(
            {
                **ag,
                "prev_x": arrays["agent/prev_x"] if ag["has_prev"] else None,
                "prev_action": arrays["agent/prev_action"] if ag["has_prev_action"] else None,
                **{n: arrays[f"agent/{n}"] for n in ("trace_ids", "trace_w", "trace_birth")},
            }
        )
        q.check_consistency()
    except CheckpointError:
        raise
    except (
        ConfigError,
        KeyError,
        ValueError,
        TypeError,
        IndexError,
        AssertionError,
        AttributeError,
    ) as exc:
        raise fail(f"incompatible or inconsistent contents: {type(exc).__name__}: {exc}") from None
    return agent
