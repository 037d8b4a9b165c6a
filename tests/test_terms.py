"""The contract every rule term keeps (one test over every registered term), and the lab
book's list of the rules, one to one with the modules."""

import importlib
import inspect
import re
from pathlib import Path

import pytest

from ca_river.model.scene import SCHEMA
from ca_river.model.terms import TERMS

MODEL_MD = Path(__file__).resolve().parent.parent / "docs" / "model.md"


@pytest.mark.parametrize("term", TERMS, ids=[t.name for t in TERMS])
def test_term_has_its_equation_its_keys_and_a_numpy_twin(term):
    module = importlib.import_module(f"ca_river.model.terms.{term.name}")
    doc = module.__doc__ or ""
    assert len(doc.strip()) > 80, f"{term.name}: the module docstring should give its equation"
    for key in term.keys:
        section, name = key.split(".")
        assert name in SCHEMA[section], f"{term.name}: {key} is not a scene key"
    for key in term.keys:
        # the docstring names each key that enables or sets the term (dotted or by its material name)
        assert key in doc or key.split(".")[1] in doc, f"{term.name}: docstring does not name {key}"
    kernel = {n for n, f in inspect.getmembers(module) if n.startswith("ti_") and getattr(f, "__module__", "") == module.__name__}
    assert kernel or term.name == "boundaries", f"{term.name}: no ti.func"
    if not term.kernel_only:
        for name in kernel - {"ti_inside", "ti_is_wall", "ti_mix32", "ti_draw", "ti_block_cell", "ti_wake_around"}:
            twin = name[3:]
            assert callable(getattr(module, twin, None)), f"{term.name}: {name} has no numpy twin {twin}"


def test_every_rule_key_belongs_to_a_term():
    claimed = {key for t in TERMS for key in t.keys}
    orphans = [f"rules.{k}" for k in SCHEMA["rules"] if k != "preset" and f"rules.{k}" not in claimed]
    assert not orphans, f"rule keys no term reads: {orphans}"


def test_the_lab_book_lists_the_terms_one_to_one_with_the_modules():
    text = MODEL_MD.read_text()
    section = text.split("## The rules of one step", 1)[1].split("\n## ", 1)[0]
    named = set(re.findall(r"`terms/(\w+)\.py`", section))
    modules = {p.stem for p in (Path(importlib.import_module("ca_river.model.terms").__file__).parent).glob("*.py")} - {"__init__"}
    assert named == modules == {t.name for t in TERMS}, (named ^ modules)
