"""docs/thesis.md is the one place the code and docs cite for the thesis's equations and readings.

Checked here, on the repository's .py, .md and .toml files (text only, no imports of the code):
every citation `thesis.md S<section>[ item(s) N[-M]]` names a section heading and item label that
exist in docs/thesis.md; no file cites the old, external digest any more; every
`tests/<file>.py::<test>` that docs/thesis.md names as the place a claim is checked exists; and
every parameter name it quotes is one a controller, the estimator or the vehicle's modes declare.
"""

from __future__ import annotations

import importlib.util
import os
import re
from pathlib import Path

import pytest

from companion.control import CONTROLLER_NAMES, vehicle_param_specs
from companion import planners
from companion.planners import PLANNER_NAMES, planner_class

ROOT = Path(__file__).resolve().parent.parent
DOC = ROOT / "docs" / "thesis.md"
SUFFIXES = {".py", ".md", ".toml"}
SKIP_DIRS = {"out", "build", "dist", "node_modules", "__pycache__"}

SECTION = r"S\d+(?:\.\d+)?"
# "thesis.md S4.3 item 2", "thesis.md S3 items 1-3", "thesis.md S4.5-4.6 item 3",
# "thesis.md S4.1, S4.2", "thesis.md S4.4-S4.6"; line breaks inside a docstring or paragraph allowed.
CITATION = re.compile(
    rf"thesis\.md\s+(?P<sections>{SECTION}(?:\s*(?:[-–]|,)\s*S?\d+(?:\.\d+)?)*)"
    r"(?:\s+items?\s+(?P<first>\d+)(?:\s*[-–]\s*(?P<last>\d+))?)?"
)
HEADING = re.compile(rf"^#{{2,4}} ({SECTION})\b", re.MULTILINE)
# "**S4.3 item 2**", "**S4.5–S4.6 item 3**"
ITEM_LABEL = re.compile(rf"\*\*({SECTION})(?:–({SECTION}))? item (\d+)\*\*")
TEST_REF = re.compile(r"(tests/test_\w+\.py)::(test_\w+)")
CODE_SPAN = re.compile(r"`([^`\n]+)`")
# PARAM_NAME style (upper case with an underscore); `SF_KPT_X/Y/Z`, `SM_KD1_*`, `*_E_FLOOR` allowed
UPPER_NAME = re.compile(r"(?<![A-Za-z0-9])[A-Z][A-Z0-9]*(?:_[A-Z0-9]+)+(?![a-z0-9])")
# Written so that this file does not match itself.
# documents outside the repository a maintainer with a clone cannot read
RETIRED = (re.compile(r"\bSPE[C]\b"), re.compile(r"/work/share[d]"), re.compile(r"\bDESIG[N]\.md\b"),
           re.compile(r"\bMAVLINK_NOTE[S]\b"))


def repository_files():
    """The .py, .md and .toml files of the checkout (hidden folders such as .venv, .git skipped)."""
    for folder, dirs, files in os.walk(ROOT):
        dirs[:] = [d for d in dirs if not d.startswith(".") and d not in SKIP_DIRS and not d.endswith(".egg-info")]
        for name in files:
            path = Path(folder, name)
            if path.suffix in SUFFIXES:
                yield path


@pytest.fixture(scope="module")
def texts():
    return {path.relative_to(ROOT).as_posix(): path.read_text(encoding="utf-8") for path in repository_files()}


@pytest.fixture(scope="module")
def doc():
    text = DOC.read_text(encoding="utf-8")
    sections = set(HEADING.findall(text))
    items = {}
    for first, second, number in ITEM_LABEL.findall(text):
        group = (first, second) if second else (first,)
        items.setdefault(int(number), []).append(group)
    return sections, items


def cited_sections(token: str) -> list[str]:
    """'S4.5-4.6' -> ['S4.5', 'S4.6']; 'S4.1, S4.2' -> ['S4.1', 'S4.2']."""
    return ["S" + part.lstrip("S") for part in re.split(r"\s*(?:[-–]|,)\s*", token)]


def unresolved(citation: re.Match, sections: set, items: dict) -> list[str]:
    """What a citation names that docs/thesis.md lacks (empty when it resolves)."""
    cited = cited_sections(citation["sections"])
    missing = [s for s in cited if s not in sections]
    if citation["first"]:
        first = int(citation["first"])
        last = int(citation["last"] or first)
        # an item of a list shared by two sections may be cited by either section or by the pair
        missing += [f"{'/'.join(cited)} item {n}" for n in range(first, last + 1)
                    if not any(set(cited) <= set(group) for group in items.get(n, []))]
    return missing


def test_doc_keeps_every_section_id(doc):
    sections, _ = doc
    expected = {f"S{n}" for n in range(12)} | {f"S4.{n}" for n in range(1, 9)}
    assert expected <= sections


def test_item_labels_are_unique(doc):
    _, items = doc
    repeated = [(group, n) for n, groups in items.items() for group in set(groups) if groups.count(group) > 1]
    assert not repeated


def test_citations_are_found_in_code_and_docs(texts):
    # the scan itself must work: the code cites the doc in many places
    found = {name for name, text in texts.items() if name != "docs/thesis.md" and CITATION.search(text)}
    assert {"companion/reference.py", "companion/control/state_feedback.py", "docs/control.md"} <= found


def test_every_citation_resolves(texts, doc):
    sections, items = doc
    broken = [f"{name}: {m.group(0)!r} -> {', '.join(missing)}"
              for name, text in texts.items() for m in CITATION.finditer(text)
              if (missing := unresolved(m, sections, items))]
    assert not broken, "\n".join(broken)


def test_resolver_rejects_a_missing_item(doc):
    sections, items = doc

    def check(rest: str) -> list[str]:
        # built in two pieces so that the repository scan does not read these as citations
        return unresolved(CITATION.search("docs/thesis" + ".md " + rest), sections, items)

    assert not check("S4.3 item 2")
    assert not check("S4.5-4.6 item 3")
    assert not check("S4.2 item 1")  # the list S4.1–S4.2 shares
    assert not check("S3 items 1-3")
    assert check("S4.3 item 99") == ["S4.3 item 99"]
    assert check("S13") == ["S13"]
    assert check("S4.4 items 2-4") == ["S4.4 item 4"]


def test_no_file_cites_the_retired_digest(texts):
    hits = [f"{name}:{text.count(chr(10), 0, m.start()) + 1}: {m.group(0)}"
            for name, text in texts.items() for pattern in RETIRED for m in pattern.finditer(text)]
    assert not hits, "\n".join(hits)


def test_named_tests_exist(doc):
    text = DOC.read_text(encoding="utf-8")
    refs = set(TEST_REF.findall(text))
    assert refs  # S11 names where each check is tested
    missing = [f"{file}::{name}" for file, name in sorted(refs)
               if not (ROOT / file).is_file()
               or not re.search(rf"^(?:async )?def {name}\(", (ROOT / file).read_text(encoding="utf-8"), re.MULTILINE)]
    assert not missing, "\n".join(missing)


def planner_module_exists(name: str) -> bool:
    """A registered planner whose module is in this checkout (the baselines may come later)."""
    return importlib.util.find_spec(planners._REGISTRY[name].split(":")[0]) is not None


def test_quoted_parameter_names_exist():
    import companion.control.common as common
    import companion.control.sliding_mode as sliding_mode

    from companion.modes.registry import MODES
    from companion.vehicle import Vehicle
    params = {p.name for name in CONTROLLER_NAMES for p in vehicle_param_specs(name)}
    params |= {p.name for p in Vehicle.PARAMS}  # the flight logic's and its modes' (THROW's TH_*)
    params |= {p.name for name in PLANNER_NAMES if planner_module_exists(name) for p in planner_class(name).PARAMS}
    params |= {value for mode in MODES for value in mode.TELEMETRY}  # the modes' NAMED_VALUE telemetry
    constants = {n for module in (common, sliding_mode) for n in vars(module) if n.isupper()}

    def known(token: str) -> bool:
        return (token in params or token in constants
                or any(p.startswith(token + "_") or p.endswith("_" + token) for p in params))

    quoted = {token for span in CODE_SPAN.findall(DOC.read_text(encoding="utf-8")) if "::" not in span
              for token in UPPER_NAME.findall(span)}
    assert {"Q_TALIGN_LIT", "SF_KPR_X", "BD_JINV_LIT"} <= quoted
    unknown = sorted(token for token in quoted if not known(token))
    assert not unknown, unknown
