"""The documents that describe the tree must not drift from it.

Every path written in backticks in ARCHITECTURE.md (a word with a slash, or a
file name with an extension, rooted at the repository) must exist; every
Rust module of every crate must be placed by it (its own path, or a
directory below the crate's `src/` that holds it); the README must name the
two set-up commands that .ci/run relies on; and the workspace's declared
`rust-version` must be one every dependency builds with.
"""
import json
import re
import subprocess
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
    two = readme.split("## The two commands", 1)[1].split("\n## ", 1)[0]
    # The main job is the survey; every test is run-all.sh.
    assert "    cargo run --release -p sitl -- survey\n" in two
    assert "    bash tests/run-all.sh\n" in two
    assert "bash tests/run-all.sh" in (ROOT / ".ci" / "run").read_text()


def _workspace_crates():
    cargo = (ROOT / "Cargo.toml").read_text()
    members = re.search(r"members\s*=\s*\[([^\]]*)\]", cargo).group(1)
    return re.findall(r'"([^"]+)"', members)


def test_every_module_is_placed_by_architecture():
    named = set(_paths_in(ROOT / "ARCHITECTURE.md"))
    named_dirs = {p.rstrip("/") for p in named}
    unplaced = []
    for crate in _workspace_crates():
        assert crate in named_dirs or f"{crate}/" in named, f"crate {crate} is not in the code map"
        src = ROOT / crate / "src"
        for f in sorted(src.rglob("*.rs")):
            rel = f.relative_to(ROOT).as_posix()
            if f.name in ("lib.rs", "main.rs", "mod.rs", "tests.rs") or "/tests/" in rel:
                continue
            ancestors = [p.relative_to(ROOT).as_posix() for p in f.parents
                         if src in p.parents]  # directories strictly below src/
            if rel not in named and not any(a in named_dirs for a in ancestors):
                unplaced.append(rel)
    assert not unplaced, f"modules ARCHITECTURE.md does not place: {unplaced}"


def test_rust_version_covers_every_dependency():
    declared = re.search(r'rust-version\s*=\s*"([0-9.]+)"',
                         (ROOT / "Cargo.toml").read_text()).group(1)
    meta = json.loads(subprocess.run(
        ["cargo", "metadata", "--format-version", "1", "--locked"], cwd=ROOT,
        capture_output=True, text=True, check=True).stdout)
    version = lambda v: tuple(int(x) for x in v.split("."))  # noqa: E731
    too_new = [(p["name"], p["rust_version"]) for p in meta["packages"]
               if p.get("rust_version") and version(p["rust_version"]) > version(declared)]
    assert not too_new, f"rust-version {declared} is older than these need: {too_new}"
