"""Documented defaults do not drift from the code: the documentation's
keyword tables are the env's option declarations, its policy tables the gain
dataclasses, its results tables the committed reports; and every link of
the README and the documentation pages (docs/, the MkDocs site of
mkdocs.yml) leads to a file and a heading that exist."""

import ast
import inspect
import re
from pathlib import Path

import pytest
from conftest import REPO

from ctrlgym import controllers
from ctrlgym.baselines.tools import site
from ctrlgym.envs import options, plant
from ctrlgym.envs.arm.redundant_arm import RedundantArmEnv
from ctrlgym.envs.base import COMMON_OPTIONS
from ctrlgym.envs.fjr.flexible_joint import FlexibleJointArmEnv
from ctrlgym.envs.multirotor.hexarotor import HexarotorEnv
from ctrlgym.envs.multirotor.quadrotor import QuadrotorEnv

README = (REPO / "README.md").read_text()
#: the site's pages generated from the code at build time (docs/hooks.py)
GENERATED = {*site.env_pages(), "gallery.md", "controllers.md"}
#: the site's pages, in its order (mkdocs.yml's nav), and those written in docs/
NAV = re.findall(r"^\s+- [^:]+: (\S+\.md)$", (REPO / "mkdocs.yml").read_text(), re.M)
PAGES = [p for p in NAV if p not in GENERATED]
#: the README and every page, one text: where a table or a mark is looked for
DOCS = "\n".join([README] + [(REPO / "docs" / p).read_text() for p in PAGES])
ENV_CLASSES = [RedundantArmEnv, FlexibleJointArmEnv, QuadrotorEnv, HexarotorEnv]


def _table(header: str, occurrence: int = 0):
    start = -1
    for _ in range(occurrence + 1):
        start = DOCS.index(header, start + 1)
    lines = DOCS[start:].splitlines()[2:]
    rows = []
    for line in lines:
        if not line.startswith("|"):
            break
        rows.append([c.strip() for c in line.strip("|").split("|")])
    return rows


@pytest.mark.parametrize("cls", ENV_CLASSES, ids=lambda c: c.__name__)
def test_the_keyword_table_is_the_option_declaration(cls):
    """The documentation shows exactly the tables generated from the
    declarations: the env's own ``OPTIONS`` (a common option it declares
    again, with its own default, among them) and, once, the options every
    env has; together they are every keyword the env takes."""
    own_names = {o.name for o in cls.OPTIONS}
    own = tuple(o for o in cls.options() if o.name in own_names)
    assert options.markdown_table(own) in DOCS
    assert DOCS.count(options.markdown_table(COMMON_OPTIONS)) == 1
    common = {o.name for o in COMMON_OPTIONS}
    assert own_names | common == {o.name for o in cls.options()}


@pytest.mark.parametrize("cls", ENV_CLASSES, ids=lambda c: c.__name__)
def test_the_plant_table_is_the_plant_declaration(cls):
    """The documented plant parameters and their ranges are ``cls.PLANT``'s."""
    table = "\n".join("  " + r for r in plant.markdown_table(cls.PLANT).splitlines())
    assert table in DOCS


@pytest.mark.parametrize("cls", ENV_CLASSES, ids=lambda c: c.__name__)
def test_signature_and_docstring_come_from_the_options(cls):
    declared = {o.name: o.default for o in cls.options()}
    sig = {k: p.default for k, p in inspect.signature(cls).parameters.items()}
    assert sig == declared
    for name, default in declared.items():
        assert f"``{name}`` = ``{default!r}``" in cls.__doc__


@pytest.mark.parametrize("cls", ENV_CLASSES, ids=lambda c: c.__name__)
def test_defaults_are_what_the_env_uses(cls):
    env = cls()
    for o in cls.options():
        if o.default is not None:
            assert env.config[o.name] == pytest.approx(o.parse(cls.env_id, o.default, env.config))


ENVS = [(0, RedundantArmEnv.env_id), (1, FlexibleJointArmEnv.env_id), (2, QuadrotorEnv.env_id)]


@pytest.mark.parametrize("occurrence, env_id", ENVS)
def test_the_policy_gains_match_the_dataclasses(occurrence, env_id):
    rows = {
        r[0].split()[0].strip("`"): r[2] for r in _table("| policy | law | gains |", occurrence)
    }
    table = controllers.gain_table(env_id)
    assert set(rows) == set(table)
    for name, gains in table.items():
        for g, default, _, _ in gains:
            m = re.search(rf"`{g}` = `?([^ `,]+)", rows[name])
            assert m, f"{name}.{g} not documented"
            assert ast.literal_eval(m.group(1)) == default, (name, g)


@pytest.mark.parametrize("occurrence, env_id", ENVS)
def test_the_default_policy_is_marked(occurrence, env_id):
    rows = _table("| policy | law | gains |", occurrence)
    marked = [r[0].split()[0].strip("`") for r in rows if "(default)" in r[0]]
    assert marked == [controllers.default_name(env_id)]


def test_ci_runs_exactly_the_readmes_test_command():
    """``.ci/run`` ends with the second command of the README's quick start,
    and the README's fast tier is that command with ``-m "not slow"``."""
    root = Path(__file__).resolve().parents[1]
    quick = README.split("## Quick start", 1)[1].split("```bash", 1)[1].split("```", 1)[0]
    install, test = [line.strip() for line in quick.strip().splitlines()]
    assert install.startswith("bash install.sh && python train.py")
    ci = (root / ".ci" / "run").read_text().strip().splitlines()
    assert ci[-1] == test
    assert f'{test} -m "not slow"' in README


#: a README table quoted from a committed results file: ``<!-- table: PATH -->``
#: on the line before it (PATH relative to the repository)
RESULTS_MARK = re.compile(r"<!-- table: (results/\S+) -->")


def test_the_results_tables_are_the_committed_result_files():
    """Every results table the README quotes is, row for row, in the
    committed report it names (so a re-run report and the README cannot
    drift apart, and the README's numbers survive the machine)."""
    repo = REPO
    marks = list(RESULTS_MARK.finditer(DOCS))
    assert marks, "the documentation quotes no results table"
    for m in marks:
        path = repo / m.group(1)
        assert path.is_file(), f"{m.group(1)} is not committed"
        rows = set(path.read_text(encoding="utf-8").splitlines())
        table = []
        for line in DOCS[m.end() :].lstrip("\n").splitlines():
            if not line.startswith("|"):
                break
            table.append(line)
        assert len(table) >= 3, f"no table after the mark of {m.group(1)}"
        missing = [row for row in table if row not in rows]
        assert not missing, f"{m.group(1)} has no rows {missing}"


def _slug(heading: str) -> str:
    """GitHub's (and MkDocs' toc) anchor of a heading: lower case, spaces to
    hyphens, punctuation but - and _ dropped."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def _anchors(path: Path) -> set[str]:
    text = re.sub(r"```.*?```", "", path.read_text(), flags=re.S)  # no headings in code
    return {_slug(h) for h in re.findall(r"^#+ (.*)$", text, re.M)}


#: a Markdown link or image target: ](target)
LINK = re.compile(r"\]\(([^)\s]+)\)")


def test_every_link_of_the_readme_and_the_pages_resolves():
    """Each relative link of README.md and docs/*.md names a file of the
    repository (tracked or generated by a test: none here), and its #anchor,
    if any, a heading of that file; every page is in the site's nav and the
    README's list."""
    docs = sorted(p.name for p in (REPO / "docs").glob("*.md"))
    assert sorted(PAGES) == docs, "mkdocs.yml's nav and docs/*.md differ"
    assert GENERATED <= set(NAV), "a generated page is not in mkdocs.yml's nav"
    assert all(f"(docs/{p})" in README for p in docs if p != "index.md")
    broken = []
    for page in [REPO / "README.md"] + [REPO / "docs" / p for p in docs]:
        text = re.sub(r"```.*?```", "", page.read_text(), flags=re.S)
        for target in LINK.findall(text):
            if re.match(r"^[a-z]+:", target):
                continue  # http(s), mailto
            file, _, anchor = target.partition("#")
            dest = (page.parent / file).resolve() if file else page
            generated = dest.is_relative_to(REPO / "docs") and (
                dest.relative_to(REPO / "docs").as_posix() in GENERATED
            )
            if generated:
                continue  # a page of the site only (its text: test_the_generated_pages_...)
            if not dest.exists():
                broken.append(f"{page.name}: {target} (no file)")
            elif anchor and dest.suffix == ".md" and anchor not in _anchors(dest):
                broken.append(f"{page.name}: {target} (no heading)")
    assert not broken, broken


def test_the_generated_pages_show_the_declarations():
    """Each env's generated page holds its own keyword table, its success
    text, every observation slice and every reference policy's gain table;
    the controllers page lists every registered policy."""
    pages = site.env_pages()
    assert len(pages) == len(ENV_CLASSES)
    for cls in ENV_CLASSES:
        page = pages[f"envs/{site.env_slug(cls.env_id)}.md"]
        own_names = {o.name for o in cls.OPTIONS}
        own = tuple(o for o in cls.options() if o.name in own_names)
        assert options.markdown_table(own) in page
        assert cls.SUCCESS[1:] in page
        for name, sl in cls().obs_slices.items():
            assert f"| {sl.start}–{sl.stop - 1} | `{name}` | {sl.stop - sl.start} |" in page
        for m in cls.METRICS:
            assert f"| `{m.name}` | {m.unit or '-'} |" in page
        for name, rows in controllers.gain_table(cls.env_id).items():
            assert f"### `{name}`" in page
            for gain, default, unit, _ in rows:
                assert f"| `{gain}` | `{default!r}` | {unit or '-'} |" in page
    ctrl = site.controllers_page()
    for cls in ENV_CLASSES:
        for name in controllers.names(cls.env_id):
            assert f"| `{name}`" in ctrl


#: the package's modules whose public functions the API reference renders
#: (not tests/, docs/ or runs/)
DOCUMENTED_DIRS = ("envs", "controllers", "baselines")
DOCUMENTED_FILES = ("__init__.py", "train.py")


def _parameters(fn, method: bool) -> list[str]:
    """``fn``'s parameter names, without the ``self``/``cls`` of a method."""
    a = fn.args
    names = [p.arg for p in a.posonlyargs + a.args]
    static = any(isinstance(d, ast.Name) and d.id == "staticmethod" for d in fn.decorator_list)
    if method and not static and names and names[0] in ("self", "cls"):
        names = names[1:]
    names += [p.arg for p in a.kwonlyargs]
    names += [p.arg for p in (a.vararg, a.kwarg) if p is not None]
    return names


def _public_functions(tree):
    """(name, node, is a method) of the public module-level functions and the
    public methods of the public classes of a module's AST."""
    functions = (ast.FunctionDef, ast.AsyncFunctionDef)
    for node in tree.body:
        if isinstance(node, functions) and not node.name.startswith("_"):
            yield node.name, node, False
        elif isinstance(node, ast.ClassDef) and not node.name.startswith("_"):
            for item in node.body:
                if isinstance(item, functions) and not item.name.startswith("_"):
                    yield f"{node.name}.{item.name}", item, True


def test_every_public_function_with_parameters_documents_them():
    """Every public function and public method of the package (envs/,
    controllers/, baselines/, the root ``__init__.py`` and ``train.py``)
    that takes parameters has a Google-style docstring with an ``Args:``
    section, which the API reference (mkdocstrings) renders."""
    files = [REPO / f for f in DOCUMENTED_FILES]
    for d in DOCUMENTED_DIRS:
        files += sorted((REPO / d).rglob("*.py"))
    assert len(files) > len(DOCUMENTED_FILES), "no modules found"
    missing = []
    for path in files:
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        for name, node, method in _public_functions(tree):
            if _parameters(node, method) and "Args:" not in (ast.get_docstring(node) or ""):
                missing.append(f"{path.relative_to(REPO).as_posix()}:{name}")
    assert not missing, "public functions without an Args: section:\n" + "\n".join(missing)
