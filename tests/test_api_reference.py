"""The API reference (docs/api/*.md, mkdocstrings) names every public module of vtfic, so that any public
function's documentation is on the site."""

import re
from pathlib import Path

import vtfic

SRC = Path(vtfic.__file__).parent
API = Path(__file__).parents[1] / "docs" / "api"


def _modules() -> set[str]:
    out = set()
    for path in SRC.rglob("*.py"):
        rel = path.relative_to(SRC.parent).with_suffix("")
        if any(part.startswith("_") and part != "__init__" for part in rel.parts):
            continue
        out.add(".".join(rel.parts).removesuffix(".__init__"))
    return out


def test_every_public_module_is_in_the_api_reference():
    documented = {m for page in API.glob("*.md") for m in re.findall(r"^::: (\S+)", page.read_text(), re.M)}
    missing = _modules() - documented - {"vtfic"}   # the package itself: its version only
    assert not missing, "not in docs/api/*.md: " + ", ".join(sorted(missing))
    assert not documented - _modules(), "docs/api names modules that do not exist"
