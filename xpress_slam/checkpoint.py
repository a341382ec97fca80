"""Checkpoints of a running pipeline: its state objects as bytes, and back. Pure: no file I/O.

The state objects (odometry, loop closure, pose graph) are pickled as they are, by a pickler that
knows the few things plain pickle cannot take:

* a process or thread pool becomes ``None`` (the object starts a new one when it needs one);
* a future (a loop verification still running in a worker) is waited for and stored with its
  result, so the resumed run collects it exactly as the uninterrupted one would;
* an object that holds nothing but its config and C++ helpers built from it (the loop verifier and
  its KISS-ICP registration) is stored as its config and built again;
* objects that define ``__getstate__`` (``RadarOdometry`` rebuilds its C++ voxel map) do the rest.

The pose graph is wrapped in a ``JournaledGraph``, which records the calls that build it and
replays them on loading (gtsam's iSAM2 cannot be pickled); so a checkpoint depends only on the
graph's public methods, not on its internals.
"""

from __future__ import annotations

import io
import pickle
from concurrent.futures import Executor, Future
from typing import Any

CHECKPOINT_VERSION = 2
"""2: the state of the frame loop (``odometry.pipeline.FrameLoopState``)."""


class ResolvedFuture:
    """A finished future's result (or exception), standing in for the future in a checkpoint."""

    def __init__(self, result: Any = None, exception: BaseException | None = None):
        self._result, self._exception = result, exception

    def done(self) -> bool:
        return True

    def result(self, timeout: float | None = None) -> Any:
        if self._exception is not None:
            raise self._exception
        return self._result

    def cancel(self) -> bool:
        return False


def _none() -> None:
    return None


def _rebuilt_from_config() -> tuple[type, ...]:
    """Classes whose instances are their config and nothing else that a checkpoint must keep."""
    from .backend.verification import LoopVerifier

    return (LoopVerifier,)


class _StatePickler(pickle.Pickler):

    def __init__(self, *args: Any, **kwargs: Any):
        super().__init__(*args, **kwargs)
        self.rebuilt = _rebuilt_from_config()

    def reducer_override(self, obj: Any) -> Any:
        if type(obj) in self.rebuilt:
            return type(obj), (obj.config,)
        if isinstance(obj, Executor):
            return _none, ()
        if isinstance(obj, Future):
            try:
                return ResolvedFuture, (obj.result(), None)
            except Exception as exc:  # the resumed run meets the same failure
                return ResolvedFuture, (None, exc)
        return NotImplemented


def dumps_state(state: Any) -> bytes:
    """Pickle ``state`` (pools dropped, running futures waited for)."""
    buf = io.BytesIO()
    _StatePickler(buf, protocol=pickle.HIGHEST_PROTOCOL).dump({"version": CHECKPOINT_VERSION, "state": state})
    return buf.getvalue()


def loads_state(data: bytes) -> Any:
    """The state pickled by ``dumps_state`` (ValueError if it is not one of ours or of another version)."""
    try:
        payload = pickle.loads(data)
    except Exception as exc:
        raise ValueError(f"not a readable checkpoint ({exc})") from None
    if not isinstance(payload, dict) or payload.get("version") != CHECKPOINT_VERSION:
        raise ValueError("a checkpoint of another version of xpress_slam")
    return payload["state"]


class JournaledGraph:
    """A pose graph that records the calls building it (``add_*``, ``update``) so it can be pickled by
    replaying them; every other attribute is the wrapped graph's."""

    RECORDED_PREFIXES = ("add_", "update")

    def __init__(self, graph: Any):
        self.__dict__["graph"] = graph
        self.__dict__["journal"] = []

    def __getattr__(self, name: str) -> Any:
        attr = getattr(self.__dict__["graph"], name)
        if callable(attr) and name.startswith(self.RECORDED_PREFIXES):
            def recorded(*args: Any, **kwargs: Any) -> Any:
                self.__dict__["journal"].append((name, args, kwargs))
                return attr(*args, **kwargs)
            return recorded
        return attr

    def __getstate__(self) -> dict[str, Any]:
        graph = self.__dict__["graph"]
        return {"cls": type(graph), "config": graph.config, "journal": list(self.__dict__["journal"])}

    def __setstate__(self, state: dict[str, Any]) -> None:
        graph = state["cls"](state["config"])
        for name, args, kwargs in state["journal"]:
            getattr(graph, name)(*args, **kwargs)
        self.__dict__["graph"] = graph
        self.__dict__["journal"] = list(state["journal"])
