"""The docs stay true to the code: the generated config-key page equals its generator's output, and every
page of docs/ is in mkdocs.yml's nav (the strict build, `mkdocs build --strict` in .ci/run, checks links)."""
import re
from pathlib import Path

import pytest

from liquefy import docs_keys

ROOT = Path(__file__).resolve().parents[1]


def test_config_keys_page_is_what_the_generator_writes():
    foreign = docs_keys.foreign_providers()
    if foreign:
        pytest.skip(f"kinds or effects from other packages are registered ({foreign}): the committed page is of "
                    "liquefy's own")
    page = (ROOT / docs_keys.PAGE).read_text()
    assert page == docs_keys.page(), "docs/config_keys.md is stale: run python -m liquefy.docs_keys"


def test_config_keys_page_lists_every_kind_and_key():
    text = docs_keys.page()
    for kind in ("cyclic_biaxial", "drained_triaxial", "undrained_triaxial", "isotropic_compression"):
        assert f"## {kind}\n" in text
    # a key of each section kind: [test], [sample], [loading] and a contact parameter
    for key in ("allow_implausible", "compaction_friction_deg", "q_amp", "friction_deg"):
        assert re.search(rf"^\s+{key}\s", text, re.M), key
    assert "## triaxial\n" not in text  # an alias is named in its kind's first line, not a section of its own


def test_check_mode_reports_a_stale_page(tmp_path, capsys):
    (tmp_path / "docs").mkdir()
    (tmp_path / docs_keys.PAGE).write_text(docs_keys.page() + "an edit by hand\n")
    assert docs_keys.main(["--root", str(tmp_path), "--check"]) == 1
    assert "differs" in capsys.readouterr().out
    assert docs_keys.main(["--root", str(tmp_path)]) == 0
    assert docs_keys.main(["--root", str(tmp_path), "--check"]) == 0


def test_every_docs_page_is_in_the_nav():
    nav = set(re.findall(r":\s*([\w/.-]+\.md)\s*$", (ROOT / "mkdocs.yml").read_text(), re.M))
    pages = {p.relative_to(ROOT / "docs").as_posix() for p in (ROOT / "docs").rglob("*.md")}
    assert pages - nav == set(), "pages missing from mkdocs.yml's nav"
    assert nav - pages == set(), "nav entries without a page"


def test_readme_is_short_and_runs_the_suite_as_ci_does():
    readme = (ROOT / "README.md").read_text()
    assert len(readme.splitlines()) <= 150
    command = "pip install -e '.[test]' && python -m pytest -q"
    assert command in readme
    assert command in (ROOT / ".ci" / "run").read_text()
