"""``python train.py reproduce hexarotor`` (baselines/experiments/hexarotor.py):
the figures are written, the hexarotor holds a tilted hover that the
quadrotor cannot, and its circle tracking is unaffected by a swaying attitude."""

from __future__ import annotations

import pytest

from ctrlgym.baselines.experiments import hexarotor

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.mark.slow
def test_reproduce_hexarotor(tmp_path):
    summary = hexarotor.reproduce(tmp_path, seeds=(0,))
    names = {p.rsplit("/", 1)[-1] for p in summary["files"]}
    assert names == {"hexarotor_tilted_hover.png", "hexarotor_tracking.png"}
    for name in names:
        data = (tmp_path / name).read_bytes()
        assert len(data) > 1000 and data.startswith(PNG)
    rows = {r["key"]: r for r in summary["rows"]}
    hexa, quad, sway = rows["hover-hexarotor"], rows["hover-quadrotor"], rows["circle-sway"]
    assert max(hexa["max_ex_last"]) < 1e-3
    assert max(hexa["max_att_last_deg"]) < 0.1
    # level vs 10 deg roll, 10 deg pitch: 14.1 deg
    assert min(quad["max_att_last_deg"]) > 13.0
    assert max(sway["max_ex_last"]) < 1e-4
    assert "| tilted hover, hexarotor |" in hexarotor.format_summary(summary)
