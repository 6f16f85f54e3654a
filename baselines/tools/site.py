"""Pages of the documentation site generated from the code (``mkdocs.yml``'s
hook ``docs/hooks.py`` adds them at build time), so that they cannot drift
from it, as Gymnasium generates its env pages:

- :func:`env_page`: one env's page from its declarations (module docstring,
  ``SUCCESS``, observation layout, ``OPTIONS``, ``METRICS``, ``VARIANTS``)
  and its reference policies with their gains;
- :func:`controllers_page`: every reference policy of every env, linked to
  its env page;
- :func:`gallery_page`: every committed figure, with the page that shows it.
"""

from __future__ import annotations

import inspect
import re
from pathlib import Path

import gymnasium as gym

from ...controllers import registry
from ...envs import options, registration
from ...envs.base import COMMON_OPTIONS


def env_slug(env_id: str) -> str:
    """``ctrlgym/Quadrotor-v0`` -> ``quadrotor``: the page's file name.

    Args:
        env_id: the env id.

    Returns:
        The name without namespace and version, lower case.
    """
    return env_id.split("/")[-1].split("-v")[0].lower()


def _first_paragraph(doc: str | None) -> str:
    text = inspect.cleandoc(doc or "")
    return text.split("\n\n")[0].replace("\n", " ").strip()


def _env_facts(env_id: str) -> tuple[type, list[str], str]:
    """(the env's class, its observation-layout table rows, its action text),
    from one default env."""
    env = gym.make(env_id)
    try:
        base = env.unwrapped
        rows = ["| entries | name | size |", "|---|---|---|"]
        for name, s in base.obs_slices.items():
            rows.append(f"| {s.start}–{s.stop - 1} | `{name}` | {s.stop - s.start} |")
        space = env.action_space
        unit = getattr(base, "ACTION_UNIT", "")
        lo, hi = space.low.min(), space.high.max()
        action = f"Box of shape {space.shape}, in [{lo:g}, {hi:g}] {unit}".strip()
        return type(base), rows, action
    finally:
        env.close()


def env_page(env_id: str) -> str:
    """The Markdown page of ``env_id``: what the module docstring says first,
    success, the observation layout and action, the keywords (the env's own;
    the options every env has are on the overview page), metrics, variants
    and the registered reference policies with their gains.

    Args:
        env_id: the id of a registered env.

    Returns:
        The page's Markdown.
    """
    cls, layout, action = _env_facts(env_id)
    module = inspect.getmodule(cls)
    own_names = {o.name for o in cls.OPTIONS}
    own = tuple(o for o in cls.options() if o.name in own_names)
    out = [
        f"# `{env_id}`",
        "",
        "*Generated from the code (`ctrlgym.baselines.tools.site`); the prose, frames "
        "and equations are in [The environments](../envs.md) and [Theory](../theory.md).*",
        "",
        _first_paragraph(module.__doc__),
        "",
        "## Success",
        "",
        cls.SUCCESS[0].upper() + cls.SUCCESS[1:] + ".",
        "",
        "## Observation and action",
        "",
        f"Observation: {sum(1 for _ in layout) - 2} named slices (`env.unwrapped.obs_slices`):",
        "",
        *layout,
        "",
        f"Action: {action}.",
        "",
        "## Keywords",
        "",
        f"`gym.make({env_id!r}, **keywords)`; besides these, the "
        f"{len(COMMON_OPTIONS)} options every env has "
        "([The environments](../envs.md)).",
        "",
        options.markdown_table(own),
        "",
        "## Metrics",
        "",
        "Reported per episode by `train.py eval` (the `info` series, reduced):",
        "",
        "| metric | unit | reduction | meaning |",
        "|---|---|---|---|",
        *(
            f"| `{m.name}` | {m.unit or '-'} | {m.reducer} | {options.table_cell(m.doc)} |"
            for m in cls.METRICS
        ),
        "",
        "## Variants",
        "",
        "`train.py bench` and the contract tests run each (`VARIANTS`):",
        "",
        "| variant | keywords |",
        "|---|---|",
        *(f"| `{k}` | `{_fmt_kw(v)}` |" for k, v in cls.VARIANTS.items()),
        "",
    ]
    out += _policy_section(env_id)
    return "\n".join(out)


def _fmt_kw(kw: dict) -> str:
    text = ", ".join(f"{k}={v!r}" for k, v in kw.items()) or "(the defaults)"
    return text.replace("|", "\\|")


def _policy_section(env_id: str) -> list[str]:
    if env_id not in registry.POLICIES:
        return []
    default = registry.DEFAULT_POLICY.get(env_id)
    out = [
        "## Reference policies",
        "",
        "`train.py eval --env ID --policy NAME` or `ctrlgym.controllers.make(NAME, env)`; "
        "gains with `--set NAME.gain=value` or as keywords. The equation numbers are "
        "[Theory](../theory.md)'s.",
        "",
    ]
    gains = registry.gain_table(env_id)
    for name, cls in registry.POLICIES[env_id].items():
        mark = " (default)" if name == default else ""
        out += [f"### `{name}`{mark}", "", _first_paragraph(cls.__doc__), ""]
        rows = gains.get(name) or []
        if rows:
            out += ["| gain | default | unit | meaning |", "|---|---|---|---|"]
            out += [f"| `{g}` | `{d!r}` | {u or '-'} | {doc} |" for g, d, u, doc in rows]
            out.append("")
    return out


def env_pages() -> dict[str, str]:
    """``envs/<slug>.md`` -> page, for every env ctrlgym registers."""
    return {f"envs/{env_slug(e)}.md": env_page(e) for e in registration.ENV_IDS}


def controllers_page() -> str:
    """The reference policies of every env, one table per env (name, what it
    is, number of gains), each linked to its env page's section."""
    out = [
        "# Controllers",
        "",
        "*Generated from the policy registry (`ctrlgym.controllers.register`).* "
        "Each analytic controller is a policy with SB3's `predict(obs, state)` "
        "protocol, built by `ctrlgym.controllers.make(name, env, **gains)` "
        "for a Gymnasium env or a native batch; its gains are a dataclass with "
        "units, refused by name when out of range. The equations are "
        "[Theory](theory.md)'s, cited in each docstring.",
        "",
    ]
    for env_id in registration.ENV_IDS:
        if env_id not in registry.POLICIES:
            continue
        slug = env_slug(env_id)
        default = registry.DEFAULT_POLICY.get(env_id)
        gains = registry.gain_table(env_id)
        out += [
            f"## [`{env_id}`](envs/{slug}.md#reference-policies)",
            "",
            "| policy | what it is | gains |",
            "|---|---|---|",
        ]
        for name, cls in registry.POLICIES[env_id].items():
            mark = " (default)" if name == default else ""
            what = _first_paragraph(cls.__doc__).replace("|", "\\|")
            out.append(f"| `{name}`{mark} | {what} | {len(gains.get(name) or [])} |")
        out.append("")
    return "\n".join(out)


_IMAGE = re.compile(r"!\[([^\]]*)\]\(([^)\s]+\.png)\)")


def gallery_page(docs_dir: Path, pages: list[str]) -> str:
    """Every figure the pages show (``![caption](file.png)``), grouped by the
    page that shows it, linked there.

    Args:
        docs_dir: the documentation folder.
        pages: the pages to scan, paths relative to ``docs_dir``.

    Returns:
        The gallery page's Markdown.
    """
    out = [
        "# Gallery",
        "",
        "Every figure of the documentation, with the page that explains it.",
        "",
    ]
    for page in pages:
        text = (docs_dir / page).read_text()
        found = _IMAGE.findall(text)
        if not found:
            continue
        title = text.splitlines()[0].lstrip("# ").strip()
        out += [f"## [{title}]({page})", ""]
        for caption, src in found:
            out += [f"![{caption}]({src})", "", f"*{caption}*" if caption else "", ""]
    return "\n".join(out)
