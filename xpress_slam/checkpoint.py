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

A pickle can name any function to call while it loads (``os.system`` ...), so a checkpoint is loaded only
when every global it names is one a checkpoint holds (``admitted``): xpress_slam's own classes, numpy's
array and dtype reconstruction, a few containers of the standard library. ``refused_global`` finds any
other by reading the pickle's opcodes, without running any of it; the loader refuses them too.
"""

from __future__ import annotations

import builtins
import importlib
import io
import pickle
import pickletools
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


SAFE_GLOBALS = frozenset(
    [("collections", n) for n in ("deque", "OrderedDict", "defaultdict")]
    + [("builtins", n) for n in ("set", "frozenset", "list", "dict", "tuple", "bytearray", "bytes", "str", "int",
                                 "float", "complex", "bool", "slice", "range")]
    + [("numpy", "dtype"), ("numpy", "ndarray")]
    + [(f"{core}.{mod}", n) for core in ("numpy.core", "numpy._core")
       for mod, n in (("multiarray", "_reconstruct"), ("multiarray", "scalar"), ("numeric", "_frombuffer"))])
"""The globals of other packages a checkpoint may name: containers and numpy's reconstruction of arrays,
dtypes and scalars (under numpy 1's and numpy 2's module names)."""
OWN_PACKAGE = "xpress_slam"
OWN_EXCLUDED = ("xpress_slam.cli", "xpress_slam.io", "xpress_slam.plotting", "xpress_slam.simulation")
"""xpress_slam's modules that hold no state of a run (command line, file writers, plots, the simulator)."""
OWN_FUNCTIONS = frozenset({("xpress_slam.checkpoint", "_none")})
"""The only functions (not classes) of xpress_slam a checkpoint names."""


def admitted(module: str, name: str) -> bool:
    """Whether a checkpoint may name the global ``module.name``: one of ``SAFE_GLOBALS``, an exception class of
    the standard library (a failed loop verification), or a class of xpress_slam's state-holding modules
    (or one of ``OWN_FUNCTIONS``). Names with a dot (attributes of attributes) are never admitted."""
    if "." in name:
        return False
    if (module, name) in SAFE_GLOBALS:
        return True
    if module == "builtins":
        obj = getattr(builtins, name, None)
        return isinstance(obj, type) and issubclass(obj, Exception)
    own = module == OWN_PACKAGE or module.startswith(OWN_PACKAGE + ".")
    if not own or any(module == m or module.startswith(m + ".") for m in OWN_EXCLUDED):
        return False
    if (module, name) in OWN_FUNCTIONS:
        return True
    try:
        return isinstance(getattr(importlib.import_module(module), name, None), type)
    except ImportError:
        return False


_STRING_OPS = {"SHORT_BINUNICODE", "BINUNICODE", "BINUNICODE8", "UNICODE", "STRING", "BINSTRING",
               "SHORT_BINSTRING"}
_GET_OPS = {"GET", "BINGET", "LONG_BINGET"}
_PUT_OPS = {"PUT", "BINPUT", "LONG_BINPUT"}


def refused_global(data: bytes) -> str | None:
    """The first global the pickle ``data`` names that ``admitted`` refuses (``"module.name"``), or None; read
    from the opcodes, nothing run. A global whose name cannot be read for sure is refused as well.
    ValueError when ``data`` is not a pickle."""
    pushed: list[Any] = []  # what each op left on top of the stack, when it is a known string (else None)
    memo: dict[int, Any] = {}
    try:
        for op, arg, _ in pickletools.genops(data):
            if op.name in _STRING_OPS:
                pushed.append(arg)
            elif op.name in _GET_OPS:
                pushed.append(memo.get(arg))
            elif op.name == "MEMOIZE":
                memo[len(memo)] = pushed[-1] if pushed else None
            elif op.name in _PUT_OPS:
                memo[arg] = pushed[-1] if pushed else None
            elif op.name in ("GLOBAL", "INST"):
                module, name = str(arg).split(" ", 1)
                if not admitted(module, name):
                    return f"{module}.{name}"
                pushed.append(None)
            elif op.name == "STACK_GLOBAL":
                module, name = (pushed[-2], pushed[-1]) if len(pushed) >= 2 else (None, None)
                if not (isinstance(module, str) and isinstance(name, str)):
                    return "a global whose name is computed"
                if not admitted(module, name):
                    return f"{module}.{name}"
                pushed.append(None)
            else:
                pushed.append(None)
    except Exception as exc:
        raise ValueError(f"not a readable checkpoint ({exc})") from None
    return None


class _StateUnpickler(pickle.Unpickler):
    """Loads only what ``admitted`` admits."""

    def find_class(self, module: str, name: str) -> Any:
        if not admitted(module, name):
            raise pickle.UnpicklingError(f"refused global {module}.{name}")
        return super().find_class(module, name)


def dumps_state(state: Any) -> bytes:
    """Pickle ``state`` (pools dropped, running futures waited for)."""
    buf = io.BytesIO()
    _StatePickler(buf, protocol=pickle.HIGHEST_PROTOCOL).dump({"version": CHECKPOINT_VERSION, "state": state})
    return buf.getvalue()


def loads_state(data: bytes) -> Any:
    """The state pickled by ``dumps_state`` (ValueError if it is not one of ours or of another version, or names
    a global a checkpoint never holds: nothing of such a pickle is run)."""
    refused = refused_global(data)
    if refused is not None:
        raise ValueError(f"refused: it names {refused}, which no checkpoint of xpress_slam holds")
    try:
        payload = _StateUnpickler(io.BytesIO(data)).load()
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
