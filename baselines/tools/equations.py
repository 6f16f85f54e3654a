"""The documentation's display equations, typeset offline as MathML.

A page writes a display equation as a fenced ``math`` block of LaTeX, the
form GitHub renders too. Several numbered equations go in one ``gather``
environment, one row each, numbered with ``\\tag{n}``::

    ```math
    \\begin{gather}
    \\Lambda = (J M^{-1} J^\\top)^{-1} \\tag{7} \\\\
    \\bar J = M^{-1} J^\\top \\Lambda \\tag{8}
    \\end{gather}
    ```

The site's build (``docs/hooks.py``) replaces each block by one MathML
``<math display="block">`` per row, with the row's number beside it.
:func:`latex2mathml.converter.convert` does the conversion, so nothing is
fetched at build time and no script runs in the reader's browser: browsers
render MathML themselves (MathML Core), with no network connection and no
CDN. A row that cannot be converted stops the build with its page and text.
"""

from __future__ import annotations

import html
import re

#: the environments whose rows are separate equations (the outer one of a block)
_ROW_ENVS = ("gather", "gather*", "align", "align*")
_FENCE = re.compile(r"^```math[ \t]*\n(.*?)^```[ \t]*$", re.M | re.S)
_TAG = re.compile(r"\\tag\{([^{}]*)\}")
_ENV = re.compile(r"\\(begin|end)\{([^{}]*)\}")


def _top_level(latex: str, token: str) -> list[int]:
    """Offsets of ``token`` outside braces and inner environments."""
    found, depth, i = [], 0, 0
    while i < len(latex):
        if latex.startswith("\\begin{", i) or latex.startswith("\\end{", i):
            depth += 1 if latex.startswith("\\begin{", i) else -1
            i = latex.index("}", i) + 1
            continue
        if latex.startswith(token, i) and depth == 0:
            found.append(i)
            i += len(token)
            continue
        c = latex[i]
        if c == "\\":  # an escaped character (\{, \\ inside braces) or a command
            i += 2
            continue
        depth += {"{": 1, "}": -1}.get(c, 0)
        i += 1
    return found


def _split(latex: str, token: str) -> list[str]:
    cuts = _top_level(latex, token)
    starts = [0] + [c + len(token) for c in cuts]
    ends = cuts + [len(latex)]
    return [latex[a:b] for a, b in zip(starts, ends)]


def rows(latex: str) -> list[tuple[str, str | None]]:
    """The equations of a ``math`` block: (LaTeX, number or None) per row.

    Args:
        latex: the block's text: one equation, or one ``gather``/``align``
            environment whose rows are ``\\\\``-separated equations.

    Returns:
        The rows in order, each without its ``\\tag`` and, for ``align``,
            without its alignment marks ``&``.

    Raises:
        ValueError: a row with two tags, or an environment left open.
    """
    body = latex.strip()
    m = re.fullmatch(r"\\begin\{([^{}]*)\}(.*)\\end\{\1\}", body, re.S)
    if m and m[1] in _ROW_ENVS:
        parts = _split(m[2], "\\\\")
    else:
        parts = [body]
    out = []
    for part in parts:
        tags = _TAG.findall(part)
        if len(tags) > 1:
            raise ValueError(f"one \\tag per row, got {tags} in {part.strip()!r}")
        text = _TAG.sub("", part)
        text = "".join(_split(text, "&"))
        if not text.strip():
            continue
        opened = [e for kind, e in _ENV.findall(text) if kind == "begin"]
        closed = [e for kind, e in _ENV.findall(text) if kind == "end"]
        if sorted(opened) != sorted(closed):
            raise ValueError(f"unbalanced environments in {text.strip()!r}")
        out.append((text.strip(), tags[0] if tags else None))
    return out


def to_mathml(latex: str) -> str:
    """One equation as a MathML ``<math display="block">`` element.

    Args:
        latex: the equation, without ``\\tag`` or top-level ``&``.

    Returns:
        The element's markup.

    Raises:
        ValueError: a command that the converter does not know (it would be
            shown as its name) or that it cannot convert.
    """
    from latex2mathml.converter import convert  # the docs extra

    try:
        out = convert(latex, display="block")
    except Exception as exc:  # the converter's own errors name no equation
        raise ValueError(f"cannot typeset {latex!r}: {type(exc).__name__}: {exc}") from exc
    unknown = re.findall(r">(\\[A-Za-z]+)<", out)
    if unknown:
        raise ValueError(f"cannot typeset {latex!r}: unknown command(s) {unknown}")
    return out


def render(markdown: str) -> str:
    """Every fenced ``math`` block of a page as HTML: one
    ``<div class="equation">`` per row, holding its MathML (in a
    ``<div class="eqbody">``, which scrolls when the row is wider than the
    page) and, for a numbered row, ``<span class="eqno">(n)</span>``.

    Args:
        markdown: the page.

    Returns:
        The page with its ``math`` blocks replaced (the rest unchanged).

    Raises:
        ValueError: a row that cannot be typeset, naming it.
    """

    def block(m: re.Match) -> str:
        divs = []
        for latex, tag in rows(m[1]):
            number = f'<span class="eqno">({html.escape(tag)})</span>' if tag else ""
            body = f'<div class="eqbody">{to_mathml(latex)}</div>'
            divs.append(f'<div class="equation">{body}{number}</div>')
        return "\n" + "\n".join(divs) + "\n\n"

    return _FENCE.sub(block, markdown)
