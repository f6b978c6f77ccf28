"""Packed parameters generated from their pydantic models: the kernels' float and integer vectors.

A kernel reads its options from two flat vectors, floats and integers, because numba compiles a loop over
arrays far better than over objects.  Nothing here is numbered by hand:

* every scalar leaf of the model gets a slot named by its dotted path, upper-cased with ``_`` for ``.``
  (``fdfe.trigger.delta_f_max`` → ``FDFE_TRIGGER_DELTA_F_MAX``): a float or an optional float (NaN for
  None) in the float vector; an int, a bool or a ``Literal`` (its index among the Literal's values) in
  the integer vector.  A new option in the model is packed without a line here;
* what a kernel needs computed from the options (a discretised matrix, the legs' positions) is a named
  `Derived` slot of a given size, beside the leaves;
* the slots' offsets are an `enum.IntEnum` (``F.FDFE_TRIGGER_DELTA_F_MAX``), which numba reads as a
  compile-time constant, so ``f[F.NAME]`` costs what ``f[17]`` does;
* each ``Literal`` leaf also gets an IntEnum of its codes (`Layout.codes`:
  ``FORM.DOB == 3``), so the kernels compare against a name, never a bare number.

The kernels' state is packed the same way (`Row`): a state class declares its named rows, each a view
into one of a few batch-first blocks, and the blocks' offsets are IntEnums generated from the declarations
(`offsets`), so a new state field is one line and a call unboxes a few arrays, not one per field.

Because the offsets are baked into the compiled kernels, the modules that define a layout's models are in
`vtfic.kernels.SOURCES`: editing them recompiles every kernel.
"""

from __future__ import annotations

import enum
import typing
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel


@dataclass(frozen=True)
class Derived:
    """A slot computed from the parameters: ``value(params, ctx)`` gives ``size`` numbers (a scalar when 1);
    ``integer``: the slot is in the integer vector."""

    name: str
    value: Callable[..., Any]
    size: int = 1
    integer: bool = False


def cycles(seconds: float, period: float) -> int:
    """A time [s] as a whole number of control periods, at least one (for a derived slot)."""
    return max(1, int(round(seconds / period)))


def slot_name(path: str) -> str:
    """``fdfe.trigger.delta_f_max`` → ``FDFE_TRIGGER_DELTA_F_MAX``."""
    return path.replace(".", "_").upper()


def _kind(annotation) -> str | None:
    """'float', 'int' or 'literal' for a packable leaf's annotation, else None."""
    args = [a for a in typing.get_args(annotation) if a is not type(None)]
    if typing.get_origin(annotation) is Literal and all(isinstance(a, str) for a in typing.get_args(annotation)):
        return "literal"
    if annotation is bool or annotation is int:
        return "int"
    if annotation is float or (len(args) == 1 and args[0] is float):
        return "float"
    return None


def leaves(model: type[BaseModel], prefix: str = "", skip: tuple[str, ...] = ()) -> Iterator[tuple[str, str, Any]]:
    """(dotted path, kind, annotation) of every packable scalar leaf of ``model``, depth first, in field
    order; sections named in ``skip`` (dotted paths) are left out."""
    for name, info in model.model_fields.items():
        path = prefix + name
        if path in skip:
            continue
        ann = info.annotation
        if isinstance(ann, type) and issubclass(ann, BaseModel):
            yield from leaves(ann, path + ".", skip)
            continue
        kind = _kind(ann)
        if kind is not None:
            yield path, kind, ann


def _get(params: BaseModel, path: str):
    for key in path.split("."):
        params = getattr(params, key)
    return params


class Layout:
    """The float and integer vectors of one model: its packable leaves, then the ``derived`` slots.

    ``skip``: sections (dotted paths) whose leaves are not packed; ``sections``: if given, only the leaves
    under these are (``()``: none, the derived slots alone).  ``F`` and ``I`` are the IntEnums of the two
    vectors' offsets; `pack` fills them."""

    def __init__(
        self,
        name: str,
        model: type[BaseModel],
        derived: tuple[Derived, ...] = (),
        skip: tuple[str, ...] = (),
        sections: tuple[str, ...] | None = None,
    ):
        self.model = model
        self._leaves = [
            leaf
            for leaf in leaves(model, skip=skip)
            if sections is None or any(leaf[0].startswith(s + ".") for s in sections)
        ]
        self._derived = derived
        floats: dict[str, int] = {}
        ints: dict[str, int] = {}
        self._literals: dict[str, tuple[str, ...]] = {}
        for path, kind, ann in self._leaves:
            table = floats if kind == "float" else ints
            table[slot_name(path)] = len(table)
            if kind == "literal":
                self._literals[path] = typing.get_args(ann)
        self._float_size, self._int_size = len(floats), len(ints)
        for d in derived:
            table = ints if d.integer else floats
            if d.name in table:
                raise ValueError(f"derived slot {d.name} has the name of a leaf")
            table[d.name] = self._int_size if d.integer else self._float_size
            if d.integer:
                self._int_size += d.size
            else:
                self._float_size += d.size
        # generated at run time: their members are the slots' names, which mypy cannot know (Any); mypy's
        # functional-Enum analysis wants a literal name and a class, not an attribute: a false positive
        self.F: Any = enum.IntEnum(f"{name}F", floats)  # type: ignore[misc]
        self.I: Any = enum.IntEnum(f"{name}I", ints)  # type: ignore[misc]

    @property
    def sizes(self) -> tuple[int, int]:
        """(floats, integers)."""
        return self._float_size, self._int_size

    def codes(self, path: str) -> Any:
        """The IntEnum of a ``Literal`` leaf's codes: each value upper-cased, ``-`` as ``_``."""
        values = self._literals[path]
        return enum.IntEnum(slot_name(path), {v.upper().replace("-", "_"): k for k, v in enumerate(values)})

    def pack(self, params: BaseModel, ctx: Any = None) -> tuple[np.ndarray, np.ndarray]:
        """(floats, integers) of ``params``; ``ctx`` is passed to the derived slots."""
        f = np.zeros(self._float_size)
        i = np.zeros(self._int_size, dtype=np.int64)
        for path, kind, ann in self._leaves:
            value = _get(params, path)
            name = slot_name(path)
            if kind == "float":
                f[self.F[name]] = np.nan if value is None else value
            elif kind == "literal":
                i[self.I[name]] = typing.get_args(ann).index(value)
            else:
                i[self.I[name]] = value
        for d in self._derived:
            vector, at = (i, self.I[d.name]) if d.integer else (f, self.F[d.name])
            vector[at : at + d.size] = d.value(params, ctx)
        return f, i


class Row:
    """One named row of a state block, declared in a subclass of a NamedTuple of blocks:
    ``x = Row("leg_f")`` makes ``state.x`` the view ``state.leg_f[:, X]`` ((B, n) of a (B, K, n) block, or
    (B,) of a (B, K) one); ``Row("robot_f", 3)`` a row 3 wide, ``state.robot_f[:, X : X + 3]`` (B, 3).

    The rows of a block are laid out in the order they are declared; `offsets` gives their offsets as an
    IntEnum for the kernels (``s.leg_f[b, LF.X, j]``), `block_size` the block's size, `zero_blocks` the blocks."""

    def __init__(self, block: str, width: int | None = None):
        self.block, self.width = block, width

    def __set_name__(self, owner: type, name: str) -> None:
        layout = owner.__dict__.get("_rows")
        if layout is None:
            layout = {}
            owner._rows = layout  # type: ignore[attr-defined]  # the class's own layout, set once
        rows = layout.setdefault(self.block, [])
        self.name, self.offset = name, sum(r.width or 1 for r in rows)
        rows.append(self)

    def __get__(self, state: Any, owner: Any = None) -> np.ndarray:
        block = getattr(state, self.block)
        return block[:, self.offset] if self.width is None else block[:, self.offset : self.offset + self.width]


def block_size(cls: type, block: str) -> int:
    """The rows a block of a state class spans (each `Row`'s width, or 1)."""
    rows: list[Row] = cls._rows[block]  # type: ignore[attr-defined]  # set by Row
    return sum(r.width or 1 for r in rows)


#: a block's dtype by the last letter of its name (``leg_f``, ``robot_i``, ``leg_b``)
_BLOCK_DTYPES = {"f": np.float64, "i": np.int64, "b": np.bool_}


def zero_blocks(cls: type, B: int, n: int) -> dict[str, np.ndarray]:
    """Every block of a state class, zeroed, by name: a ``leg_*`` block (B, rows, n), a ``robot_*`` one
    (B, rows); the name's last letter gives the dtype (``f`` float, ``i`` int64, ``b`` bool)."""
    out: dict[str, np.ndarray] = {}
    for block in cls._rows:  # type: ignore[attr-defined]  # set by Row
        rows = block_size(cls, block)
        shape = (B, rows, n) if block.startswith("leg_") else (B, rows)
        out[block] = np.zeros(shape, dtype=_BLOCK_DTYPES[block[-1]])
    return out


def offsets(cls: type, block: str, name: str) -> Any:
    """The offsets of a block's rows as an IntEnum named ``name``: each row's name upper-cased (``LF.X``).
    Any: mypy cannot know a functional enum's members."""
    members = {r.name.upper(): r.offset for r in cls._rows[block]}  # type: ignore[attr-defined]  # set by Row
    return enum.IntEnum(name, members)  # type: ignore[misc]
