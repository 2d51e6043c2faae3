"""The result cache (the hardening issue, items 9 and 10): an entry is of one scene *name* as well
as one geometry, holds its own key, and any entry that is not what its key says (damaged, of the
wrong shape, a file of another entry) is recomputed, never used and never a crash."""

import json
import shutil

import numpy as np
import pytest

from sdfbench import cache
from sdfbench.frame import HIT, Frame
from sdfbench.scene.model import from_dict


def _scene(name):
    return from_dict(
        {
            "name": name,
            "camera": {"eye": [0, 0, -3], "target": [0, 0, 0], "size": [8, 6]},
            "shape": {"type": "sphere", "radius": 1.0},
        },
        source=f"{name}.toml",
    )


def _frame(value):
    return Frame(
        np.full((2, 3), value, np.float32),
        np.full((2, 3), HIT, np.uint8),
        np.tile(np.float32([0, 0, -1]), (2, 3, 1)),
        np.zeros((2, 3), np.int32),
        meta={"v": value},
    )


@pytest.fixture
def folder(tmp_path, monkeypatch):
    monkeypatch.setenv("SDFBENCH_CACHE", str(tmp_path))
    return tmp_path


def test_the_key_holds_the_scene_name_the_hash_does_not():
    alpha, beta = _scene("alpha"), _scene("beta")
    assert alpha.hash == beta.hash  # the same geometry: compare's scene check treats them alike
    assert cache.key("frame", [alpha], size=[8, 6]) != cache.key("frame", [beta], size=[8, 6])
    assert cache.key("frame", [alpha], size=[8, 6]) == cache.key(
        "frame", [_scene("alpha")], size=[8, 6]
    )
    assert cache.key("frame", [alpha]) != cache.key("reference", [alpha])


def test_a_cached_report_frame_names_its_own_scene(folder):
    """Before: after `report alpha.toml`, `report beta.toml` of the same geometry showed alpha's
    name (the frame's meta, the verdict, the speed rows, the Pareto file)."""
    from sdfbench.report.html import _frame_for

    a, _ = _frame_for(_scene("alpha"), "sphere", {}, (8, 6), None)
    b, _ = _frame_for(_scene("beta"), "sphere", {}, (8, 6), None)
    assert (a.meta["scene"], b.meta["scene"]) == ("alpha", "beta")
    again, _ = _frame_for(_scene("alpha"), "sphere", {}, (8, 6), None)
    assert (
        again.meta["cache_entry"] == a.meta["cache_entry"] and len(list(folder.glob("*.npz"))) == 2
    )


@pytest.mark.parametrize(
    "damage",
    [
        "{}",
        "null",
        "[1, 2]",
        '"text"',
        '{"entry": "bench-0", "value": 1}',
        '{"value": 1}',
        "[" * 3000 + "]" * 3000,
        "{trunc",
    ],
)
def test_a_data_entry_not_of_its_key_is_recomputed(folder, damage):
    """Before: valid JSON of the wrong shape ({}, null, a list) crashed every later run (exit 1)."""
    k = cache.key("bench", [], preset="quick")
    assert cache.data(k, lambda: {"rows": [1]}) == {"rows": [1]}
    (folder / f"{k}.json").write_text(damage)
    calls = []
    assert cache.data(k, lambda: calls.append(1) or {"rows": [2]}) == {"rows": [2]} and calls == [1]
    assert json.loads((folder / f"{k}.json").read_text()) == {"entry": k, "value": {"rows": [2]}}
    assert cache.data(k, lambda: 1 / 0) == {"rows": [2]}  # now valid: read, not recomputed


def test_a_frame_in_another_entrys_slot_is_recomputed(folder):
    """Before: a frame of another kind copied into an entry's file (a grid frame as the sphere's)
    was used silently: each entry now holds its own key."""
    ka, kb = (
        cache.key("frame", [_scene("a")], method="sphere"),
        cache.key("frame", [_scene("a")], method="grid"),
    )
    cache.frame(ka, lambda: _frame(1.0))
    cache.frame(kb, lambda: _frame(2.0))
    shutil.copy(folder / f"{kb}.npz", folder / f"{ka}.npz")
    assert cache.frame(ka, lambda: _frame(3.0)).meta["v"] == 3.0
    assert cache.frame(ka, lambda: 1 / 0).meta["v"] == 3.0
    (folder / f"{ka}.npz").write_bytes(b"PK\x03\x04 damaged")
    assert cache.frame(ka, lambda: _frame(4.0)).meta["v"] == 4.0
