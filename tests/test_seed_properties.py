"""Seed ranges over the whole of [0, 2**64] (issue #30): ``sweep --seeds``
either gives each seed once, in order, all inside [0, 2**32), or refuses the
text by name before building any list (a range of 10**11 seeds used to
hang). Hypothesis runs derandomised.
"""

from hypothesis import given, settings
from hypothesis import strategies as st

from ctrlgym.baselines.rl import sweep

SEED = st.one_of(
    st.integers(0, 2**64),
    st.integers(0, 200),
    st.integers(2**32 - 3, 2**32 + 3),
)


@st.composite
def _seed_text(draw):
    parts = []
    for _ in range(draw(st.integers(1, 3))):
        a = draw(SEED)
        if draw(st.booleans()):
            parts.append(f"{a}-{draw(SEED)}")
        else:
            parts.append(str(a))
    return ",".join(parts)


@settings(max_examples=200, deadline=None, derandomize=True, database=None)
@given(_seed_text())
def test_seed_ranges_up_to_2_64_parse_or_are_refused_by_name_at_once(text):
    try:
        seeds = sweep.parse_seeds(text)
    except sweep.SweepError as exc:
        assert "--seeds" in str(exc) and text in str(exc)
    else:
        assert seeds and len(seeds) == len(set(seeds)) <= sweep.MAX_SEEDS
        assert all(0 <= s < 2**32 for s in seeds)
        expected = {}
        for part in text.split(","):
            lo, _, hi = part.partition("-")
            expected.update(dict.fromkeys(range(int(lo), int(hi or lo) + 1)))
        assert seeds == list(expected)
