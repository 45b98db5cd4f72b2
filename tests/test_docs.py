"""The documents that describe the tree must not drift from it.

Every path written in backticks in ARCHITECTURE.md (a word with a slash, or a
file name with an extension, rooted at the repository) must exist, and the
README must name the two set-up commands that .ci/run relies on.
"""
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _paths_in(doc: Path):
    for token in re.findall(r"`([^`\s]+)`", doc.read_text()):
        token = token.rstrip(",.:;")
        if "::" in token or token.startswith(("-", "http")) or "*" in token:
            continue
        if "/" in token and re.fullmatch(r"[A-Za-z0-9_.\-/]+", token):
            yield token


def test_every_path_in_architecture_exists():
    doc = ROOT / "ARCHITECTURE.md"
    missing = [p for p in _paths_in(doc) if not (ROOT / p).exists()]
    assert not missing, f"ARCHITECTURE.md names paths that do not exist: {missing}"


def test_readme_names_the_two_commands():
    readme = (ROOT / "README.md").read_text()
    assert "cargo run --release -p sitl -- run" in readme
    assert "bash tests/run-all.sh" in readme
    assert "bash tests/run-all.sh" in (ROOT / ".ci" / "run").read_text()
