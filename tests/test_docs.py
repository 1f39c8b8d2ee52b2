"""The documentation: README.md is the way in, docs/*.md the reference. Every relative link in them
points to a file (and heading) that exists, every `make <target>` they name is a Makefile target,
every generated table has the one page that copies it, and the README stays short."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
FENCE = re.compile(r"^```.*?^```", re.S | re.M)
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")


def prose(page: Path) -> str:
    """The page without its fenced code blocks."""
    return FENCE.sub("", page.read_text(encoding="utf-8"))


def anchors(page: Path) -> set[str]:
    """GitHub's heading anchors of a markdown page: lower case, punctuation dropped, spaces to hyphens,
    repeats numbered -1, -2, ..."""
    seen: dict[str, int] = {}
    out = set()
    for line in prose(page).splitlines():
        m = re.match(r"#{1,6} (.+)", line)
        if not m:
            continue
        slug = re.sub(r"[^\w\- ]", "", m.group(1).strip().lower()).replace(" ", "-")
        n = seen.get(slug, 0)
        seen[slug] = n + 1
        out.add(slug if n == 0 else f"{slug}-{n}")
    return out


def test_docs_pages_exist():
    names = {p.name for p in PAGES[1:]}
    assert {"README.md", "control.md", "mvc.md", "path.md", "records.md", "sweeps.md", "performance.md", "extending.md"} <= names


def test_docs_every_relative_link_points_to_an_existing_file_and_heading():
    bad = []
    for page in PAGES:
        for target in LINK.findall(prose(page)):
            if re.match(r"[a-z]+:", target):  # http:, https:, mailto:
                continue
            path, _, anchor = target.partition("#")
            dest = (page.parent / path).resolve() if path else page
            if not dest.exists():
                bad.append(f"{page.relative_to(ROOT)}: {target}: no such file")
            elif anchor and (dest.suffix != ".md" or anchor not in anchors(dest)):
                bad.append(f"{page.relative_to(ROOT)}: {target}: no such heading")
    assert not bad, "\n".join(bad)


def test_docs_link_every_docs_page_from_the_readme():
    readme = prose(ROOT / "README.md")
    linked = {(ROOT / t.partition("#")[0]).resolve() for t in LINK.findall(readme)}
    assert set(p.resolve() for p in PAGES[1:]) <= linked


def test_docs_name_only_existing_make_targets():
    makefile = (ROOT / "Makefile").read_text(encoding="utf-8")
    targets = set(re.findall(r"^([A-Za-z][\w-]*):", makefile, re.M))
    bad, named = [], 0
    for page in PAGES:
        text = page.read_text(encoding="utf-8")
        code = "\n".join(m.group(0) for m in FENCE.finditer(text))
        # `make a b` in prose, and a line of a code block that starts with make
        commands = re.findall(r"`make ([^`]+)`", prose(page)) + re.findall(r"^make ([^#\n]+)", code, re.M)
        for command in commands:
            for t in command.split():
                if re.fullmatch(r"[A-Z_]+=\S*", t):  # a make variable (make reproduce-mvc MVC_SCALES=...)
                    continue
                named += 1
                if t not in targets:
                    bad.append(f"{page.relative_to(ROOT)}: make {t}")
    assert named > 20 and not bad, "\n".join(bad)


def test_docs_readme_quickstart_keeps_the_set_up_commands():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    for command in ("make install", "make run", "make test"):
        assert command in readme, command


def test_docs_readme_stays_a_way_in():
    assert len((ROOT / "README.md").read_text(encoding="utf-8").splitlines()) <= 300


def test_docs_every_generated_table_has_its_page():
    from test_committed_results import TABLE_PAGES

    assert set(TABLE_PAGES) == {p.name for p in (ROOT / "results" / "tables").glob("*.md")}
    assert all((ROOT / page).exists() for page in TABLE_PAGES.values())
