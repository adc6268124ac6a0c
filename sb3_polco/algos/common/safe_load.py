"""Opening a model file runs no code from it.

An SB3 ``model.zip`` keeps the objects JSON cannot hold (spaces, the policy class, schedules, numpy arrays) as
cloudpickle entries in its ``data`` file, and SB3's ``load`` unpickles them with ``cloudpickle.loads``: a crafted
file can run any code at that moment (a ``__reduce__`` returning ``os.system``). The weights (``*.pth``) are
already read with ``torch.load(weights_only=True)``.

:func:`decode_serialized_entries` unpickles those entries with a restricted unpickler instead, in the spirit of
``torch.load(weights_only=True)``: a global may be looked up only if it is on an allow-list, and only some of the
allowed globals may be *called* while unpickling:

- **called**: numpy's array, dtype, scalar and random-generator rebuilders, gymnasium's spaces, ``collections``'
  ``deque`` and ``OrderedDict``, SB3's schedule classes, a few builtin containers;
- **referenced only** (the value of an entry, never called while unpickling): policy, features-extractor and
  rollout-buffer classes of ``stable_baselines3``, ``sb3_contrib`` and ``sb3_polco``, torch activation and
  optimizer classes;
- anything else (``os.system``, ``builtins.eval``, ``getattr``, cloudpickle's by-value functions and classes, ...)
  is refused with :class:`UnsafeModelError` naming the entry and the global.

The decoded entries go to SB3's ``load`` as ``custom_objects``, so SB3 never calls ``cloudpickle.loads`` itself.
"""

from __future__ import annotations

import base64
import importlib
import io
import json
import os
import pickle
import zipfile
from typing import Any

#: rebuilders that may be called while unpickling: (module, name)
CALLABLE_GLOBALS = frozenset({
    *((prefix + module, name) for prefix in ("numpy._core.", "numpy.core.")
      for module, name in (("multiarray", "_reconstruct"), ("multiarray", "scalar"), ("numeric", "_frombuffer"))),
    ("numpy", "dtype"), ("numpy", "ndarray"),
    ("numpy.random._pickle", "__generator_ctor"), ("numpy.random._pickle", "__bit_generator_ctor"),
    ("numpy.random._pickle", "__randomstate_ctor"),
    ("numpy.random._pcg64", "PCG64"), ("numpy.random._pcg64", "PCG64DXSM"), ("numpy.random._mt19937", "MT19937"),
    ("numpy.random._philox", "Philox"), ("numpy.random._sfc64", "SFC64"),
    ("numpy.random.bit_generator", "SeedSequence"), ("numpy.random.bit_generator", "__pyx_unpickle_SeedSequence"),
    ("numpy.random._generator", "Generator"), ("numpy.random.mtrand", "RandomState"),
    ("collections", "deque"), ("collections", "OrderedDict"),
    ("builtins", "set"), ("builtins", "frozenset"), ("builtins", "slice"), ("builtins", "complex"),
    ("builtins", "bytearray"), ("builtins", "range"),
    ("stable_baselines3.common.utils", "ConstantSchedule"), ("stable_baselines3.common.utils", "FloatSchedule"),
    ("stable_baselines3.common.utils", "LinearSchedule"),
})

#: packages whose classes of the kinds below may be referenced
_CLASS_PACKAGES = ("stable_baselines3.", "sb3_contrib.", "sb3_polco.", "torch.nn.modules.activation", "torch.optim.",
                   "gymnasium.spaces.")


class UnsafeModelError(ValueError):
    """A model file asks to run something while being opened."""


def _referable_bases() -> tuple[type, ...]:
    import gymnasium
    import torch
    from stable_baselines3.common.buffers import BaseBuffer
    from stable_baselines3.common.policies import BasePolicy
    from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

    return BasePolicy, BaseFeaturesExtractor, BaseBuffer, torch.nn.Module, torch.optim.Optimizer, gymnasium.Space


def _is_callable_global(module: str, name: str, value: Any) -> bool:
    if (module, name) in CALLABLE_GLOBALS:
        return True
    import gymnasium

    # Spaces rebuild themselves by calling their class (NEWOBJ) and setting their state.
    return module.startswith("gymnasium.spaces.") and isinstance(value, type) and issubclass(value, gymnasium.Space)


class RestrictedUnpickler(pickle._Unpickler):  # the Python unpickler: its opcode table can be guarded
    """An unpickler that looks up only allowed globals and calls only the rebuilders among them."""

    dispatch = dict(pickle._Unpickler.dispatch)

    def __init__(self, file, entry: str):
        super().__init__(file)
        self.entry = entry
        self._callable: set[int] = set()

    def _refuse(self, what: str) -> None:
        raise UnsafeModelError(f"entry {self.entry!r} {what}")

    def find_class(self, module: str, name: str) -> Any:
        where = f"{module}.{name}"
        if (module, name) not in CALLABLE_GLOBALS and not module.startswith(_CLASS_PACKAGES):
            self._refuse(f"refers to {where}, which a model file may not use")
        try:
            value = getattr(importlib.import_module(module), name)
        except (ImportError, AttributeError):
            self._refuse(f"refers to {where}, which does not exist here")
        if _is_callable_global(module, name, value):
            self._callable.add(id(value))
        elif not (isinstance(value, type) and issubclass(value, _referable_bases())):
            self._refuse(f"refers to {where}, which a model file may not use")
        return value

    def _check_call(self, target: Any) -> None:
        if id(target) not in self._callable:
            self._refuse(f"would call {getattr(target, '__qualname__', type(target).__name__)} while loading")

    def load_reduce(self):
        self._check_call(self.stack[-2])
        super().load_reduce()

    def load_newobj(self):
        self._check_call(self.stack[-2])
        super().load_newobj()

    def load_newobj_ex(self):
        self._check_call(self.stack[-3])
        super().load_newobj_ex()

    def load_build(self):
        if isinstance(self.stack[-2], type):  # setting attributes of a class would patch it for the whole process
            self._refuse(f"would set attributes of the class {self.stack[-2].__qualname__}")
        super().load_build()

    def load_inst(self):
        self._refuse("uses a protocol-0 object instruction (INST)")

    def load_obj(self):
        self._refuse("uses a protocol-1 object instruction (OBJ)")

    dispatch[pickle.REDUCE[0]] = load_reduce
    dispatch[pickle.NEWOBJ[0]] = load_newobj
    dispatch[pickle.NEWOBJ_EX[0]] = load_newobj_ex
    dispatch[pickle.BUILD[0]] = load_build
    dispatch[pickle.INST[0]] = load_inst
    dispatch[pickle.OBJ[0]] = load_obj


def restricted_loads(data: bytes, entry: str = "?") -> Any:
    """``pickle.loads`` that refuses what :class:`RestrictedUnpickler` refuses."""
    return RestrictedUnpickler(io.BytesIO(data), entry).load()


def read_data_json(path: str | os.PathLike | io.BufferedIOBase) -> dict[str, Any]:
    """The ``data`` entry of a model zip, parsed. ``path`` is resolved as SB3's ``load`` does (``.zip`` added when
    the name has none); a file object is left at its position.

    :raises ValueError: not a model file: not a zip, or a zip without SB3's ``data`` entry (another zip, a
        ``torch.save`` file renamed ``.zip``), or one whose ``data`` is not a JSON object; the message names the file
    """
    from stable_baselines3.common.save_util import open_path

    owned = isinstance(path, (str, os.PathLike))
    file = open_path(path, "r", verbose=0, suffix="zip") if owned else path
    position = None if owned else file.tell()
    try:
        with zipfile.ZipFile(file) as archive:
            if "data" not in archive.namelist():
                # Refused here, not left to SB3's load: it would fail later with a bare AssertionError.
                raise ValueError(f"{path} is not a model file (a zip without the 'data' entry of a saved SB3 model)")
            data = json.loads(archive.read("data").decode())
        if not isinstance(data, dict):
            raise ValueError(f"{path} is not a model file (its 'data' entry is not a JSON object)")
        return data
    except zipfile.BadZipFile as error:
        raise ValueError(f"{path} is not a model file (not a zip archive)") from error
    except (UnicodeDecodeError, json.JSONDecodeError) as error:
        raise ValueError(f"{path} is not a model file (its 'data' entry is not JSON)") from error
    finally:
        if owned:
            file.close()
        else:
            file.seek(position)


def decode_serialized_entries(path: str | os.PathLike | io.BufferedIOBase,
                              skip: frozenset[str] | set[str] = frozenset(),
                              data: dict[str, Any] | None = None) -> dict[str, Any]:
    """
    The cloudpickle entries of a model zip's ``data``, each unpickled by :class:`RestrictedUnpickler`.

    :param path: the model zip (path or binary file object; a file object is left at its position)
    :param skip: entries not to decode (given by the caller as ``custom_objects``)
    :param data: the file's ``data`` entry as :func:`read_data_json` gave it, when the caller has read it already
    :return: ``{entry: object}``, to pass to SB3's ``load`` as ``custom_objects``
    :raises UnsafeModelError: an entry needs a global that is not allowed; the message names the file, the entry
        and the global
    """
    decoded = {}
    for key, item in (read_data_json(path) if data is None else data).items():
        if key in skip or not (isinstance(item, dict) and ":serialized:" in item):
            continue
        try:
            decoded[key] = restricted_loads(base64.b64decode(item[":serialized:"].encode()), entry=key)
        except UnsafeModelError as error:
            raise UnsafeModelError(f"{path}: {error}; nothing from the file was run. If you trust the file, load "
                                   "it with unsafe_pickle=True (command line: --unsafe-pickle)") from None
        except Exception as error:  # a damaged entry: say which
            raise ValueError(f"{path}: entry {key!r} cannot be read ({type(error).__name__}: {error})") from None
    return decoded
