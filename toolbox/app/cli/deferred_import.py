"""A library imported by name now and run at its first use (the command line's start-up).

A warm ``simulate`` loads its compiled rollout by its plan and never calls CasADi, yet every
module that builds a law starts with ``import casadi as ca``: 55 ms of a 0.39 s command.
:func:`defer_import` puts a module object in :data:`sys.modules` whose code runs at the first
read of one of its attributes. ``import casadi as ca`` then binds that object, and the
command that builds something pays for CasADi when it first builds.

This is :class:`importlib.util.LazyLoader`'s idea. That loader runs the module at any
attribute read, ``__spec__`` included, which the ``import`` statement itself reads in every
module that imports it, so it defers nothing.
"""

from __future__ import annotations

import importlib.machinery
import importlib.util
import sys
import threading
import types

#: Held while a deferred module's code runs: another thread's first read waits for the end.
_RUNNING = threading.RLock()

#: The loaders of modules of Python code (:func:`defer_import`).
_PYTHON_CODE = (importlib.machinery.SourceFileLoader, importlib.machinery.SourcelessFileLoader)


class _DeferredModule(types.ModuleType):
    """A module whose code has not run; its first missing attribute runs it."""

    def __getattr__(self, name: str) -> object:
        # Called only for a name not in the module's namespace: before the code has run, or a
        # name the module does not have (or not yet, while its own code runs in this thread).
        self._run_once()
        try:
            return self.__dict__[name]
        except KeyError:
            raise AttributeError(f"module {self.__name__!r} has no attribute {name!r}") from None

    def __dir__(self) -> list[str]:
        # dir() reads the namespace without a missing name (`{getattr(ca, n) for n in
        # dir(ca)}` at a module's import): it runs the code first, or it would list nothing.
        self._run_once()
        return sorted(self.__dict__)

    def _run_once(self) -> None:
        with _RUNNING:
            spec = self.__dict__.pop("_deferred_spec", None)
            if spec is not None:
                _run(self, spec)


def _run(module: _DeferredModule, spec: importlib.machinery.ModuleSpec) -> None:
    """Run ``module``'s code in its namespace, as the import system would have."""
    try:
        spec.loader.exec_module(module)
    except BaseException:
        # As a failed import does: the name is gone, the next import tries again.
        if sys.modules.get(spec.name) is module:
            del sys.modules[spec.name]
        raise
    module.__class__ = types.ModuleType  # its attributes are plain reads from now on


def defer_import(name: str) -> bool:
    """Let ``import name`` bind a module whose code runs at its first attribute read.

    Parameters
    ----------
    name : str
        A top-level module or package (``"casadi"``).

    Returns
    -------
    bool
        True if the import of ``name`` is now deferred; False if it was imported already, is
        not installed, is a submodule (its parent's import would run it anyway) or is a
        compiled extension (whose module is its code).

    Notes
    -----
    ``from name import x`` reads ``x``, so it runs the module at once, as does any use of
    it, ``dir(name)`` included. Only ``vars(name)`` and ``name.__dict__`` read the namespace
    without running it (none of this package's modules does). What the module's code raises
    is raised at that first read, and ``name`` leaves :data:`sys.modules` as it does after a
    failed import. For a command-line process only: a library must not change what
    ``import`` does in its user's process.
    """
    if name in sys.modules or "." in name:
        return False
    spec = importlib.util.find_spec(name)
    # Only a module of Python code (its source or bytecode) is made empty and run after; a
    # compiled extension or a built-in runs its code when its module object is made.
    if spec is None or not isinstance(spec.loader, _PYTHON_CODE):
        return False
    module = importlib.util.module_from_spec(spec)
    module._deferred_spec = spec
    module.__class__ = _DeferredModule
    sys.modules[name] = module
    return True
