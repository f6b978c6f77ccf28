"""Typed results: every experiment's table is a `Table` with named fields.

A table serialises to the plain JSON of ``results.json`` (``model_dump()``, then `vtfic.io.write_json`)
and back (``Model.model_validate(json.loads(...))``) without loss.  Fields hold the structure; mappings hold
only data dimensions (a speed [m/s], a preset, a leg, a phase, a fault case), so code reads
``table.table[1.0]["vtfic"].dev_f["RM"]["upslope"]`` and never a string path of field names.

Speeds key their mappings as floats; JSON writes them as ``"1.0"`` (what ``str(1.0)`` gives, the layout of
every earlier ``results.json``) and reading converts them back.  Missing figures (an empty window, a
ratio to zero) are ``None``, as JSON's ``null``.

The layout of ``results.json`` as a whole, with its `SCHEMA_VERSION`,
is `Reproduction`.
"""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, ConfigDict, SerializerFunctionWrapHandler, model_serializer, model_validator


class Table(BaseModel):
    """The base of every typed result: unknown keys are refused (a renamed field fails loudly, never reads as
    missing), and values are checked as they are built and as they are read back."""

    model_config = ConfigDict(extra="forbid", protected_namespaces=())

    def to_json(self) -> dict:
        """The plain-JSON form stored in ``results.json`` (float keys become strings when written)."""
        return self.model_dump()


class CaseTable(Table):
    """A table that ``results.json`` holds as a bare case label → row mapping (no ``cases`` key): its
    subclass declares ``cases: dict[str, Row]``; reading nests the mapping under ``cases`` and writing
    unnests it, so the layout of earlier files holds."""

    @model_validator(mode="before")
    @classmethod
    def _nest(cls, data: Any) -> Any:
        # a mapping with a "cases" key is the model's own form (built in code); any other is the stored one
        return {"cases": data} if isinstance(data, dict) and "cases" not in data else data

    @model_serializer(mode="wrap")
    def _unnest(self, handler: SerializerFunctionWrapHandler) -> dict:
        return handler(self)["cases"]
