"""Every pointer of the README resolves for a user of the repository: each relative
Markdown link (and each ``#anchor``) names a file or heading that is there, and every path
it mentions into the repository (``docs/...``, ``benchmarks/...``, ``tests/...``,
``src/...``) exists.  The only place outside the repository it may point to is the image
data beside the checkout, ``../shared/data``, which the README must then say where to get
(the public sources of COIL-20, COIL-100 and LSA16)."""

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
TEXT = README.read_text(encoding="utf-8")

_LINK = re.compile(r"(?<!!)\[[^\]]*\]\(([^)\s]+)\)|!\[[^\]]*\]\(([^)\s]+)\)")
_PATH = re.compile(r"(?:\.\./|\b(?:docs|benchmarks|tests|src)/)[A-Za-z0-9_./-]*")


def _anchor(heading):
    """GitHub's anchor of a heading: lower case, punctuation dropped, spaces as '-'."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def _links():
    return sorted({a or b for a, b in _LINK.findall(TEXT)})


def _paths():
    return sorted({p.rstrip(".") for p in _PATH.findall(TEXT)})


def test_the_readme_has_links_and_paths_to_check():
    assert len(_links()) >= 8 and len(_paths()) >= 10  # the patterns still find them


@pytest.mark.parametrize("target", _links())
def test_every_relative_link_resolves_to_a_file_in_the_repository(target):
    if re.match(r"[a-z][a-z0-9+.-]*:", target):  # https:, mailto:: not a file
        return
    path, _, anchor = target.partition("#")
    if not path:  # a heading of the README itself
        anchors = {_anchor(h) for h in re.findall(r"^#+ (.+)$", TEXT, re.MULTILINE)}
        assert anchor in anchors, f"README link {target!r}: no such heading"
        return
    resolved = (ROOT / path).resolve()
    assert resolved.is_relative_to(ROOT), f"README link {target!r} leaves the repository"
    assert resolved.exists(), f"README link {target!r}: {resolved} does not exist"


@pytest.mark.parametrize("path", _paths())
def test_every_path_the_readme_mentions_is_in_the_repository_or_the_data(path):
    if path.startswith("../"):
        assert path == "../shared/data" or path.startswith("../shared/data/"), \
            f"the README points to {path}, outside the repository (a user does not have it)"
        return
    assert (ROOT / path).exists(), f"the README mentions {path}, which does not exist"


def test_the_data_beside_the_checkout_is_said_where_to_get():
    data = TEXT[TEXT.index("\n## Data\n"):]
    for source in ("https://www.cs.columbia.edu/CAVE/software/softlib/coil-20.php",
                   "https://www.cs.columbia.edu/CAVE/software/softlib/coil-100.php",
                   "https://facundoq.github.io/datasets/lsa16/"):
        assert source in data, source
    assert "`../shared/data`" in data and "tests/conftest.py" in data
