"""The documentation's rules, checked on the tracked files.

- No absolute machine path in any tracked Markdown file. A machine path is one that only exists on some
  particular machine or user account: anything under /work, /home, /root, /Users, /mnt, /srv, /scratch,
  /var/folders, or a file/folder under /tmp (for example a results folder). Documented system paths that
  exist on every install the project supports are allowed: /opt/ros/jazzy, /dev/shm, /proc, /usr, /etc,
  and `/tmp` named on its own as the system's temporary directory. A path must start at a word boundary to
  count (so `https://host/home/x` is not one); `~/...` (the reader's own home) is allowed.
- README.md has at most README_MAX_LINES lines.
- README.md and docs/ hold no "issue N" reference (the product's docs are not a tracker).
- Every mention of method.md in a tracked text file is `docs/method.md` (or, inside docs/, a relative
  link to it, `[method.md](method.md)`): the conventions live in the repository, not in a file next to it.
- Every relative Markdown link in README.md and docs/ points at a file that exists, and its #anchor, if any,
  at a heading of that file (GitHub's slug rules).
- Every section a tracked source file cites as `docs/<page>.md, "Section"` (or `<page>.md "Section"`, or
  `docs/<page>.md, section)`) is a heading of that page.

Each rule is a function of text; the `test_rule_*` cases feed it a bad sample to show it can fail.
"""
from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
README_MAX_LINES = 200
SELF = Path(__file__).resolve()
TEXT_SUFFIXES = (".md", ".py", ".sh", ".yaml", ".yml", ".txt", ".cfg", ".toml", ".xml")
SKIP_DIRS = {".git", ".venv", ".setup", ".cache", "results", "build", "install", "log", "__pycache__"}

# Built from pieces so that this file does not contain the strings it looks for.
_MACHINE_ROOTS = ["wo" + "rk", "ho" + "me", "ro" + "ot", "Us" + "ers", "mnt", "srv", "scr" + "atch",
                  "var/fol" + "ders"]
MACHINE_PATH = re.compile(r"(?<![\w.\-/~])/(?:" + "|".join(_MACHINE_ROOTS) + r")/[\w.\-]"
                          r"|(?<![\w.\-/~])/t" r"mp/[\w.\-]")
ISSUE_REF = re.compile(r"\bissues?\s*#?\d+", re.IGNORECASE)
METHOD_MD = "method" + ".md"
LINK = re.compile(r"(?<!\!)\[[^\]]*\]\(([^)\s]+)\)|!\[[^\]]*\]\(([^)\s]+)\)")
HEADING = re.compile(r"^#{1,6}\s+(.*?)\s*#*\s*$")
PAGES = "method|DESIGN|ros|results|performance|setup"
CITE_QUOTED = re.compile(r"(?:docs/)?(" + PAGES + r")\.md,?\s+\"([^\"]+)\"")
CITE_BARE = re.compile(r"docs/(" + PAGES + r")\.md,\s+([A-Za-z][A-Za-z \-]*)\)")


def tracked(suffixes=(".md",)) -> list[Path]:
    """Tracked files with these suffixes (git ls-files; a walk of the tree when git is unavailable)."""
    try:
        out = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True,
                             timeout=30).stdout.split("\n")
        files = [ROOT / f for f in out if f]
    except (OSError, subprocess.SubprocessError):
        files = [p for p in ROOT.rglob("*") if p.is_file() and not SKIP_DIRS & set(p.relative_to(ROOT).parts)]
    return sorted(p for p in files if p.suffix in suffixes and p.is_file() and p.resolve() != SELF)


def product_docs() -> list[Path]:
    return [ROOT / "README.md"] + sorted((ROOT / "docs").rglob("*.md"))


# ------------------------------------------------------------------------------------------- rules
def machine_paths(text: str) -> list[str]:
    return [m.group(0) for m in MACHINE_PATH.finditer(text)]


def issue_refs(text: str) -> list[str]:
    return [m.group(0) for m in ISSUE_REF.finditer(text)]


def bad_method_refs(text: str, in_docs: bool) -> list[str]:
    """Mentions of method.md that are neither docs/method.md nor (inside docs/) a relative link to it."""
    bad = []
    for m in re.finditer(re.escape(METHOD_MD), text):
        before = text[max(0, m.start() - 5):m.start()]
        if before.endswith("docs/"):
            continue
        after = text[m.end():m.end() + 2]
        if in_docs and (before.endswith("](") or before.endswith("](./") or (before.endswith("[") and after == "](")):
            continue                                  # a relative link to docs/method.md, or its text
        bad.append(text[max(0, m.start() - 30):m.end() + 10].replace("\n", " "))
    return bad


def slug(heading: str) -> str:
    """GitHub's anchor for a heading: lower case, punctuation dropped, spaces to hyphens."""
    text = re.sub(r"[`*]", "", heading).strip().lower()
    return re.sub(r"[^\w\- ]", "", text).replace(" ", "-")


def headings(text: str) -> list[str]:
    out, fenced = [], False
    for line in text.splitlines():
        if line.startswith("```"):
            fenced = not fenced
        elif not fenced:
            m = HEADING.match(line)
            if m:
                out.append(m.group(1))
    return out


def broken_links(text: str, base: Path) -> list[str]:
    """Relative links in `text` (a file in folder `base`) whose file or #anchor does not exist."""
    bad = []
    text = re.sub(r"```.*?```", "", text, flags=re.S)
    for m in LINK.finditer(text):
        target = m.group(1) or m.group(2)
        if re.match(r"^[a-z][a-z0-9+.\-]*:", target, re.I):
            continue                                  # http:, https:, mailto:
        path, _, anchor = target.partition("#")
        dest = (base / path).resolve() if path else None
        if dest is not None and not dest.exists():
            bad.append(target)
            continue
        if anchor:
            page = dest if dest is not None else None
            if page is None or page.suffix != ".md":
                continue                              # in-page anchors are checked by the page's own links
            if anchor not in {slug(h) for h in headings(page.read_text(encoding="utf-8"))}:
                bad.append(target)
    return bad


def bad_section_citations(text: str, docs_dir: Path) -> list[str]:
    """Cited `docs/<page>.md` sections that are not headings of that page."""
    flat = re.sub(r"\s+", " ", text)
    bad = []
    for rx in (CITE_QUOTED, CITE_BARE):
        for m in rx.finditer(flat):
            page, section = docs_dir / f"{m.group(1)}.md", m.group(2).strip()
            names = {re.sub(r"`", "", h).strip().lower() for h in headings(page.read_text(encoding="utf-8"))} \
                if page.exists() else set()
            if section.lower() not in names:
                bad.append(f"{page.name}: {section!r}")
    return bad


# ------------------------------------------------------------------------------- the repository
def test_no_machine_paths_in_tracked_markdown():
    found = {str(p.relative_to(ROOT)): machine_paths(p.read_text(encoding="utf-8")) for p in tracked()}
    found = {k: v for k, v in found.items() if v}
    assert not found, f"absolute machine paths in docs: {found}"


def test_readme_is_short():
    n = len((ROOT / "README.md").read_text(encoding="utf-8").splitlines())
    assert n <= README_MAX_LINES, f"README.md has {n} lines (at most {README_MAX_LINES}); move detail to docs/"


def test_no_issue_numbers_in_product_docs():
    found = {p.name: issue_refs(p.read_text(encoding="utf-8")) for p in product_docs()}
    found = {k: v for k, v in found.items() if v}
    assert not found, f"issue references in the docs: {found}"


def test_named_doc_pages_exist():
    """Every docs/<page>.md that a tracked file names exists (a page merged away leaves no dangling name)."""
    found = {}
    for p in tracked((".py", ".md", ".sh", ".yaml")) + [ROOT / "Makefile"]:
        text = p.read_text(encoding="utf-8", errors="replace")
        bad = sorted({m.group(1) for m in re.finditer(r"\bdocs/([\w.-]+\.md)\b", text)
                      if not (ROOT / "docs" / m.group(1)).exists()})
        if bad:
            found[str(p.relative_to(ROOT))] = bad
    assert not found, f"docs pages that do not exist: {found}"


def test_no_issue_numbers_in_source():
    """Docstrings and comments explain the code, not the tracker that asked for it."""
    found = {str(p.relative_to(ROOT)): refs for p in tracked((".py", ".sh", ".yaml", ".msg"))
             if (refs := issue_refs(p.read_text(encoding="utf-8", errors="replace")))}
    assert not found, f"issue references in the source: {found}"


def test_method_md_is_always_docs_method_md():
    assert (ROOT / "docs" / METHOD_MD).exists()
    found = {}
    for p in tracked(TEXT_SUFFIXES) + [ROOT / "Makefile"]:
        in_docs = p.parent == ROOT / "docs"
        bad = bad_method_refs(p.read_text(encoding="utf-8", errors="replace"), in_docs)
        if bad:
            found[str(p.relative_to(ROOT))] = bad
    assert not found, f"references to {METHOD_MD} that are not docs/{METHOD_MD}: {found}"


def test_relative_links_resolve():
    found = {}
    for p in product_docs():
        bad = broken_links(p.read_text(encoding="utf-8"), p.parent)
        if bad:
            found[str(p.relative_to(ROOT))] = bad
    assert not found, f"broken relative links: {found}"


def test_cited_doc_sections_exist():
    found = {}
    for p in tracked((".py", ".md", ".sh")):
        bad = bad_section_citations(p.read_text(encoding="utf-8", errors="replace"), ROOT / "docs")
        if bad:
            found[str(p.relative_to(ROOT))] = bad
    assert not found, f"cited sections that docs/ does not have: {found}"


# ----------------------------------------------------------------------- the rules can fail
@pytest.mark.parametrize("text, bad", [
    ("see " + "/wo" + "rk/notes/paper.md", True),
    ("results in `" + "/t" + "mp/exp`", True),
    ("out_dir:=" + "/t" + "mp/run", True),
    ("cd " + "/ho" + "me/alice/bearing-as", True),
    ("source /opt/ros/jazzy/setup.bash; Fast DDS writes /dev/shm", False),
    ("nothing outside the project and `/t" + "mp`", False),
    ("https://example.org" + "/ho" + "me/page", False),
    ("`~/.pyenv/versions/3.12.*`", False),
])
def test_rule_machine_paths(text, bad):
    assert bool(machine_paths(text)) == bad


def test_rule_issue_refs():
    assert issue_refs("## The distributed controller (is" + "sue 4)")
    assert issue_refs("see Is" + "sue #12")
    assert not issue_refs("known issues: none; 4 drones")


def test_rule_method_refs():
    assert bad_method_refs("conventions: ../notes/" + METHOD_MD, in_docs=False)
    assert bad_method_refs("(" + METHOD_MD + "; the paper writes 1/d)", in_docs=False)
    assert bad_method_refs("see " + METHOD_MD + " here", in_docs=True)
    assert not bad_method_refs("(docs/" + METHOD_MD + ", \"Defaults\")", in_docs=False)
    assert not bad_method_refs("[method](" + METHOD_MD + "#defaults)", in_docs=True)
    assert not bad_method_refs("[" + METHOD_MD + "](" + METHOD_MD + ")", in_docs=True)
    assert bad_method_refs("[" + METHOD_MD + "](" + METHOD_MD + ")", in_docs=False)


def test_rule_links(tmp_path):
    (tmp_path / "a.md").write_text("# Title\n\n## Active-sensing gradient (13)-(19)\n")
    assert broken_links("[x](missing.md)", tmp_path) == ["missing.md"]
    assert broken_links("![fig](figures/none.png)", tmp_path) == ["figures/none.png"]
    assert broken_links("[x](a.md#no-such-heading)", tmp_path) == ["a.md#no-such-heading"]
    assert not broken_links("[x](a.md#active-sensing-gradient-13-19) [y](https://x.org/none.md)", tmp_path)


def test_rule_section_citations(tmp_path):
    (tmp_path / "method.md").write_text("# M\n\n## Defaults\n\n## Pitfalls\n")
    assert bad_section_citations('(docs/method.md, "Nope")', tmp_path) == ["method.md: 'Nope'"]
    assert bad_section_citations('(docs/method.md, "Distributed\n    pieces")', tmp_path)
    assert not bad_section_citations('(docs/method.md, "Defaults") (docs/method.md, pitfalls)', tmp_path)
