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


def test_every_module_is_placed():
    """Every Rust module of the three crates is named in ARCHITECTURE.md,
    by its own path or by the directory that holds it (so a new module
    cannot land without the map saying where it belongs)."""
    named = set(_paths_in(ROOT / "ARCHITECTURE.md"))
    unplaced = []
    for crate in ("autopilot", "mission", "sitl"):
        for f in sorted((ROOT / crate / "src").rglob("*.rs")):
            rel = f.relative_to(ROOT)
            if f.name in ("lib.rs", "main.rs"):
                continue
            candidates = {str(rel)}
            for parent in rel.parents:
                if parent == Path(crate, "src") or parent == Path("."):
                    break
                candidates.add(f"{parent}/")
            if not candidates & named:
                unplaced.append(str(rel))
    assert not unplaced, f"modules ARCHITECTURE.md does not place: {unplaced}"
