"""data/ is reproducible: `python -m vkd20 assets --check` regenerates everything and compares."""

from __future__ import annotations

import numpy as np

from tests.test_cli import run_cli
from vkd20.assets.generate import check_all
from vkd20.assets.images import read_rgba8
from vkd20.model import layout
from vkd20.scene.schema import DATA_DIR


def test_committed_assets_match_the_generators(capsys):
    code, out, err = run_cli(capsys, "assets", "--check")
    assert code == 0, err
    assert "matches" in out


def test_check_notices_a_changed_file(tmp_path):
    import shutil

    for p in DATA_DIR.glob("cube-test_*.png"):
        shutil.copy(p, tmp_path / p.name)
    from PIL import Image

    img = np.asarray(Image.open(tmp_path / "cube-test_posx.png")).copy()
    img[:40, :40] = 0
    Image.fromarray(img).save(tmp_path / "cube-test_posx.png")
    problems = check_all(tmp_path, names=[f"cube-test_{f}.png" for f in ("posx", "negx")])
    assert any(p.startswith("cube-test_posx.png") for p in problems)
    assert not any(p.startswith("cube-test_negx.png") for p in problems)


def test_atlas_layout():
    atlas = read_rgba8(DATA_DIR / "numberline_hires.png")
    assert atlas.shape[:2] == (layout.HEIGHT, layout.WIDTH) and layout.WIDTH >= 2048
    # Every cell's border band is the plain body colour: nothing to bleed across a face edge.
    for n in range(1, 21):
        x0, y0 = layout.cell_origin(n)
        cell = atlas[y0:y0 + layout.CELL, x0:x0 + layout.CELL, :3].astype(int)
        band = np.concatenate([cell[:24].reshape(-1, 3), cell[-24:].reshape(-1, 3),
                               cell[:, :24].reshape(-1, 3), cell[:, -24:].reshape(-1, 3)])
        assert np.abs(band - band[0]).max() == 0
        assert (cell.mean(axis=-1) < 100).sum() > 500     # the number is there
