"""MkDocs hooks (mkdocs.yml ``hooks:``) of ctrlgym's documentation site.

- The env pages, the controllers page and the gallery are generated from the code
  (:mod:`ctrlgym.baselines.tools.site`) at every build.
- The pages' display equations (fenced ``math`` blocks of LaTeX) are
  typeset as MathML at build time (:mod:`ctrlgym.baselines.tools.equations`).
- The committed results (``results/``: reports, their commands and figures)
  are outside ``docs/``, where the pages link them as ``../results/...`` so
  that they also read on GitHub; the site copies them to ``results/`` and
  the links follow (``results/README.md`` as ``results/contents.md``).
"""

from __future__ import annotations

import re
from pathlib import Path

from mkdocs.structure.files import File

from ctrlgym.baselines.tools import equations, site

REPO = Path(__file__).resolve().parents[1]
RESULTS_SUFFIXES = {".md", ".png", ".json", ".gif", ".mp4"}


def on_files(files, config):
    for uri, text in site.env_pages().items():
        files.append(File.generated(config, uri, content=text))
    pages = [f.src_uri for f in files if f.src_uri.endswith(".md") and "/" not in f.src_uri]
    docs = Path(config["docs_dir"])
    files.append(File.generated(config, "gallery.md", content=site.gallery_page(docs, pages)))
    files.append(File.generated(config, "controllers.md", content=site.controllers_page()))
    for path in sorted((REPO / "results").rglob("*")):
        if path.is_file() and path.suffix in RESULTS_SUFFIXES:
            uri = _site_uri(path.relative_to(REPO).as_posix())
            files.append(File.generated(config, uri, abs_src_path=str(path)))
    return files


def _site_uri(uri: str) -> str:
    """results/README.md would be the site's results/index.html, which is
    docs/results.md's page: it becomes results/contents.md."""
    return "results/contents.md" if uri == "results/README.md" else uri


_RESULTS_LINK = re.compile(r"\]\(\.\./(results/[^)#\s]*)")
_DOCS_LINK = re.compile(r"\]\(((?:\.\./)+)docs/")


_ITEM = re.compile(r"^( *)([-*+]|\d+\.) ")


def github_lists(markdown: str) -> str:
    """The pages' lists as GitHub reads them, for Python-Markdown: a list may
    follow its paragraph without a blank line, and a nested item is
    indented by 2 spaces per level (Python-Markdown wants a blank line and
    4). Fenced code is left alone."""
    out, fenced, in_list = [], False, False
    for line in markdown.split("\n"):
        if line.lstrip().startswith("```"):
            fenced = not fenced
        m = None if fenced else _ITEM.match(line)
        if m:
            if not in_list and out and out[-1].strip():
                out.append("")
            in_list = True
            line = " " * (2 * len(m[1])) + line[len(m[1]) :]
        elif not fenced and in_list:
            if not line.strip():
                in_list = False
            elif line.startswith(" "):  # an item's continuation line
                indent = len(line) - len(line.lstrip(" "))
                line = " " * (2 * indent) + line[indent:]
        out.append(line)
    return "\n".join(out)


def on_page_markdown(markdown, page, config, files):
    markdown = github_lists(markdown)
    try:
        markdown = equations.render(markdown)
    except ValueError as exc:
        raise ValueError(f"{page.file.src_uri}: {exc}") from exc
    uri = page.file.src_uri
    if uri.startswith("results/"):  # a results page linking docs/ as in the repository
        return _DOCS_LINK.sub(r"](\1", markdown)
    if "/" in uri:  # the generated env pages
        return markdown
    return _RESULTS_LINK.sub(lambda m: "](" + _site_uri(m[1]), markdown)
