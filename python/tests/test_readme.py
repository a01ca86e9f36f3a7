"""The README's Python example is python/examples/readme.py, word for word (that file is
what was run and timed), and every name it uses exists."""

from __future__ import annotations

import ast
import re

import mad


def _readme_block(repo) -> str:
    text = (repo / "README.md").read_text()
    m = re.search(r"<!-- python/examples/readme.py -->\n```python\n(.*?)```", text, re.S)
    assert m, "README.md has no Python example under the marker"
    return m.group(1)


def _example_body(repo) -> str:
    source = (repo / "python" / "examples" / "readme.py").read_text()
    tree = ast.parse(source)
    doc_end = tree.body[0].end_lineno  # the module docstring
    return "\n".join(source.splitlines()[doc_end:]).strip() + "\n"


def test_readme_example_is_the_example_file(repo):
    assert _readme_block(repo).strip() + "\n" == _example_body(repo)


def test_the_example_uses_existing_names(repo):
    tree = ast.parse(_example_body(repo))
    used = {n.attr for n in ast.walk(tree)
            if isinstance(n, ast.Attribute) and isinstance(n.value, ast.Name) and n.value.id == "mad"}
    assert used and all(hasattr(mad, name) for name in used), used
