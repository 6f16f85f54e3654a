"""The documentation's display equations: LaTeX ``math`` blocks typeset as
MathML when the site is built (ctrlgym.baselines.tools.equations), every
equation of docs/theory.md numbered once, and every "docs/theory.md (n)"
that the package cites is an equation there."""

import re

import pytest
from conftest import REPO

pytest.importorskip("latex2mathml", reason="the docs extra (install.sh installs it)")

from ctrlgym.baselines.tools import equations as E  # noqa: E402

THEORY = (REPO / "docs" / "theory.md").read_text()
MATH = re.compile(r"^```math[ \t]*\n(.*?)^```[ \t]*$", re.M | re.S)


def test_rows_split_at_the_gathers_line_breaks_and_not_inside_a_matrix():
    block = r"""\begin{gather}
\hat a = \begin{bmatrix} 0 & -a_3 \\ a_3 & 0 \end{bmatrix} \tag{1} \\
\{x\} = y \quad \text{unnumbered} \\
u = K_P e \tag{14a}
\end{gather}"""
    assert E.rows(block) == [
        (r"\hat a = \begin{bmatrix} 0 & -a_3 \\ a_3 & 0 \end{bmatrix}", "1"),
        (r"\{x\} = y \quad \text{unnumbered}", None),
        ("u = K_P e", "14a"),
    ]


def test_aligns_marks_go_and_a_matrixs_stay():
    block = r"\begin{align} x &= \begin{pmatrix} a & b \end{pmatrix} \tag{2} \end{align}"
    assert E.rows(block) == [(r"x = \begin{pmatrix} a & b \end{pmatrix}", "2")]


@pytest.mark.parametrize(
    "latex,message",
    [
        (r"x = \nosuchmacro y", r"unknown command\(s\) \['\\\\nosuchmacro'\]"),
        (r"x \tag{1} \tag{2}", "one \\\\tag per row"),
        (r"x = \begin{bmatrix} a", "unbalanced environments"),
    ],
)
def test_what_cannot_be_typeset_is_refused_naming_it(latex, message):
    with pytest.raises(ValueError, match=message):
        E.render(f"text\n\n```math\n{latex}\n```\n")


def test_a_page_gets_one_block_mathml_element_per_row_with_its_number():
    page = "before\n\n```math\n\\begin{gather}\na = b \\tag{7} \\\\\nc = d\n\\end{gather}\n```\n\nafter\n"
    out = E.render(page)
    assert out.startswith("before\n") and out.endswith("after\n")
    divs = re.findall(r'^<div class="equation">(.*)</div>$', out, re.M)
    assert len(divs) == 2
    math = '<div class="eqbody"><math xmlns="http://www.w3.org/1998/Math/MathML" display="block">'
    assert all(d.startswith(math) for d in divs)
    assert divs[0].endswith('</math></div><span class="eqno">(7)</span>')
    assert "eqno" not in divs[1]
    assert "```" not in out


def _numbers() -> list[str]:
    """The theory's equation numbers in order: the math blocks' tags and the
    '(n)' ending a line of a plain block."""
    numbers = []
    for m in re.finditer(r"^```([a-z]*)[ \t]*\n(.*?)^```[ \t]*$", THEORY, re.M | re.S):
        if m[1] == "math":
            numbers += [tag for _, tag in E.rows(m[2]) if tag]
        else:
            numbers += re.findall(r"\s\((\d+[a-z]?)\)[ \t]*$", m[2], re.M)
    return numbers


def test_every_equation_of_the_theory_typesets_and_is_numbered_once():
    blocks = MATH.findall(THEORY)
    assert len(blocks) >= 70  # the theory's equations are LaTeX, not Unicode text
    for block in blocks:
        for latex, _ in E.rows(block):
            E.to_mathml(latex)
    numbers = _numbers()
    assert len(numbers) == len(set(numbers)), sorted(n for n in numbers if numbers.count(n) > 1)
    assert len(numbers) >= 140


def test_every_equation_that_the_package_cites_is_in_the_theory():
    numbers = set(_numbers())
    cited = {}
    for path in REPO.rglob("*.py"):
        if any(part in {"tests", "site", "build", ".git"} for part in path.parts):
            continue
        text = path.read_text()
        for m in re.finditer(r"docs/theory\.md\s+((?:\(\d+[a-z]?\)(?:[-–,\s]|and|or)*)+)", text):
            for n in re.findall(r"\((\d+[a-z]?)\)", m[1]):
                cited.setdefault(n, path.relative_to(REPO).as_posix())
    assert len(cited) > 50
    missing = {n: where for n, where in cited.items() if n not in numbers}
    assert not missing, missing
