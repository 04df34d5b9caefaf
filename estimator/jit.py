"""The kernels' decorator: ``from estimator.jit import njit`` in place of numba's.

Without a build of the kernels (:mod:`estimator.native`) for these sources, :func:`njit` is
numba's ``njit``: every kernel is a numba dispatcher, compiled at its first call and cached on disk.

With one, a kernel is a :class:`Kernel`: a call from Python with the argument types the build was
made for runs the compiled function, and numba is never imported. Any other call — other argument
types, a kernel the build does not hold, an attribute of numba's dispatcher (``py_func``,
``compile``, ``signatures`` …) — first makes every kernel a numba dispatcher again (numba imported
then; the kernels' modules see dispatchers where they saw :class:`Kernel`\\ s, so kernels calling
kernels compile as usual) and then goes to numba.
"""

from __future__ import annotations

import functools
import sys
from types import ModuleType

from estimator import native

_BUILD = native.find()
_KERNELS: list[Kernel] = []
_numba_njit = None
"""numba's njit once numba is in use (no build, or a call the build does not cover)."""


class Kernel:
    """A kernel of the build, numba's dispatcher made only when a call needs it."""

    def __init__(self, py_func, options: dict) -> None:
        self._py_func = py_func
        self._options = options
        self._name = native.kernel_name(py_func)
        self._dispatcher = None
        functools.update_wrapper(self, py_func)

    def __call__(self, *args, **kwargs):
        compiled = None if kwargs else self.compiled_for(args)
        if compiled is not None:
            return compiled(*args)
        return self.dispatcher()(*args, **kwargs)

    def compiled_for(self, args: tuple):
        """The build's function for these argument types, or None (the caller asks numba)."""
        if self._dispatcher is not None or self._name not in _BUILD.names:
            return None
        return _BUILD.lookup(self._name, args)

    def dispatcher(self):
        """numba's dispatcher of this kernel (every kernel made one, see the module's docstring)."""
        if self._dispatcher is None:
            _use_numba()
        return self._dispatcher

    @property
    def py_func(self):
        return self._py_func

    def __getattr__(self, name: str):
        if name.startswith("__"):
            raise AttributeError(name)
        return getattr(self.dispatcher(), name)

    def __repr__(self) -> str:
        return f"<Kernel {self._name} (compiled ahead of time)>"


def _use_numba() -> None:
    """Every :class:`Kernel` becomes a numba dispatcher, in the module namespaces that hold it."""
    numba_njit = _numba()
    made = {}
    for kernel in _KERNELS:
        if kernel._dispatcher is None:
            kernel._dispatcher = numba_njit(**kernel._options)(kernel._py_func)
        made[id(kernel)] = kernel._dispatcher
    for module in list(sys.modules.values()):
        if not isinstance(module, ModuleType):
            continue
        namespace = module.__dict__
        for key, value in list(namespace.items()):
            if type(value) is Kernel and id(value) in made:
                namespace[key] = made[id(value)]


def njit(*args, **options):
    """numba's ``njit`` (``@njit``, ``@njit(cache=True, inline="always")``), or a :class:`Kernel`
    when this version of the sources has a build (see the module's docstring)."""
    if args and callable(args[0]) and not options:
        return njit(**options)(args[0])

    def decorate(py_func):
        if _BUILD is None or _numba_njit is not None:
            return _numba()(**options)(py_func)
        kernel = Kernel(py_func, options)
        _KERNELS.append(kernel)
        return kernel

    return decorate


def _numba():
    global _numba_njit
    if _numba_njit is None:
        from numba import njit as numba_njit

        _numba_njit = numba_njit
    return _numba_njit


def native_in_use() -> bool:
    """Whether kernels are being run from the build (no numba imported for them)."""
    return _BUILD is not None and _numba_njit is None


__all__ = ["Kernel", "native_in_use", "njit"]
