"""Reading a notebook does not build jsonschema's IRI grammar; checking an IRI still does.

(nutrunner_lib.workbook._iri: the grammar costs about 1 s of every process that imports
nbformat.) Each case runs in a fresh interpreter, one with the workbook imported first, one
without it, and both must check IRIs alike.
"""
import importlib.util
import json
import subprocess
import sys

import pytest

pytestmark = pytest.mark.skipif(importlib.util.find_spec("rfc3987_syntax") is None,
                                reason="jsonschema's IRI check (rfc3987-syntax) is not installed")

GRAMMAR = "rfc3987_syntax.syntax_helpers"      # the module that builds the parsers
IRIS = ["https://example.org/straße?q=1#ä", "urn:isbn:0451450523", "not an iri", "http://[::1"]

CODE = f"""
import json, sys
if sys.argv[1] == "workbook":
    import nutrunner_lib.workbook
import jsonschema, nbformat
from nbformat.v4 import new_notebook
nbformat.validate(nbformat.reads(nbformat.writes(new_notebook()), as_version=4))
read = {GRAMMAR!r} in sys.modules
checker = jsonschema.Draft7Validator.FORMAT_CHECKER
valid = [jsonschema.Draft7Validator({{"format": kind}}, format_checker=checker).is_valid(iri)
         for kind in ("iri", "iri-reference") for iri in {IRIS!r}]
print(json.dumps([read, valid, {GRAMMAR!r} in sys.modules]))
"""


def _run(mode: str):
    out = subprocess.run([sys.executable, "-c", CODE, mode], capture_output=True, text=True,
                         timeout=120, check=True)
    return json.loads(out.stdout)


def test_reading_a_notebook_defers_the_iri_grammar_and_iris_are_checked_as_before():
    read, valid, built = _run("workbook")
    assert not read, "the workbook's process built the IRI grammar to read a notebook"
    assert built, "checking an IRI did not load the real check"
    plain_read, plain_valid, _ = _run("plain")
    assert plain_read                       # without the workbook it is built at import
    assert valid == plain_valid and True in valid and False in valid, (valid, plain_valid)
