"""A claim of the paper judged (`Verdict`): the typed row the reproduction stores in ``results.json``
and the report reads back.  The claims and their rules are `vtfic.experiments.claims`; this module is
below both, so the report needs no experiment to read a verdict."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

VERDICTS = ("holds", "partly", "does not hold")


@dataclass(frozen=True)
class Verdict:
    """One claim judged: its ``id``, text (``claim``), the paper's figure, ours, the ``verdict`` (one of
    `VERDICTS`), ``why``, and the results key of its ``evidence``."""

    id: str
    claim: str
    paper: str
    ours: str
    verdict: str
    why: str
    evidence: str

    def __post_init__(self):
        if self.verdict not in VERDICTS:
            raise ValueError(f"claim {self.id}: verdict {self.verdict!r} is not one of {', '.join(VERDICTS)}")

    def to_dict(self) -> dict[str, str]:
        """The row ``results.json`` stores."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, row: dict) -> Verdict:
        """A stored row as a verdict (the keys of `to_dict`)."""
        return cls(**{f.name: row[f.name] for f in dataclasses.fields(cls)})
