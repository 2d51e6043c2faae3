"""Golden references that cannot collide, go stale unnoticed or get lost (the hardening issue):
distinct files for names that sanitise alike, the frame's own scene hash checked, concurrent
writers losing no manifest entry, a damaged manifest rebuilt, every damaged or stale reference
naming the command that rebuilds it."""

import multiprocessing as mp

import pytest

from sdfbench.frame import Frame
from sdfbench.scene.model import from_dict
from sdfbench.truth import golden
from sdfbench.truth.reference import reference_frame


def _scene(name, radius=1.0):
    return from_dict(
        {
            "name": name,
            "camera": {"eye": [0, 0, -3], "target": [0, 0, 0], "size": [12, 9]},
            "shape": {"type": "sphere", "radius": radius},
        },
        source=f"{name}.toml",
    )


@pytest.fixture(scope="module")
def ref_of():
    cache = {}

    def get(scene):
        if scene.hash not in cache:
            cache[scene.hash] = reference_frame(scene, 32)
        fr = cache[scene.hash]
        meta = dict(
            fr.meta, scene=scene.name
        )  # the hash leaves the name out: one build serves all names
        return Frame(fr.depth, fr.status, fr.normal, fr.steps, meta=meta, extra=dict(fr.extra))

    return get


def test_names_that_sanitise_alike_get_their_own_files(tmp_path, ref_of):
    names = ["ball 1", "ball_1", "ball/1", "ball:1", "ball\n1"]
    for n in names:
        golden.record_golden(_scene(n), ref_of(_scene(n)), tmp_path)
    files = {golden.read_manifest(tmp_path)[n]["file"] for n in names}
    assert len(files) == len(names) and "ball_1.npz" in files, files
    for n in names:
        assert golden.load_golden(_scene(n), tmp_path).meta["scene"] == n


def test_the_frames_own_scene_hash_is_checked(tmp_path, ref_of):
    a, b = _scene("a"), _scene("b", radius=0.5)
    golden.record_golden(a, ref_of(a), tmp_path)
    golden.record_golden(b, ref_of(b), tmp_path)
    (tmp_path / "a.npz").write_bytes((tmp_path / "b.npz").read_bytes())  # a's file now holds b
    with pytest.raises(golden.StaleReference, match="sdfbench golden a.toml"):
        golden.load_golden(a, tmp_path)


def test_damaged_references_name_the_fix(tmp_path, ref_of):
    a = _scene("a")
    golden.record_golden(a, ref_of(a), tmp_path)
    data = (tmp_path / "a.npz").read_bytes()
    (tmp_path / "a.npz").write_bytes(data[: len(data) // 2])
    with pytest.raises(golden.DamagedReference, match="sdfbench golden a.toml"):
        golden.load_golden(a, tmp_path)
    (tmp_path / "manifest.json").write_text('{"a": {"file": "a.n')  # truncated
    with pytest.raises(golden.DamagedReference, match="sdfbench golden a.toml"):
        golden.load_golden(a, tmp_path)
    frame, kind = golden.best_reference(a, golden.golden_size(a))  # users of references go on
    assert kind == "fresh" and frame.hit.any()


def test_a_damaged_manifest_is_rebuilt_from_the_files(tmp_path, ref_of):
    a, b = _scene("a"), _scene("b", radius=0.5)
    golden.record_golden(a, ref_of(a), tmp_path)
    (tmp_path / "manifest.json").write_text("{not json")
    golden.record_golden(b, ref_of(b), tmp_path)  # `golden` repairs what it owns
    man = golden.read_manifest(tmp_path)
    assert set(man) == {"a", "b"} and man["a"]["scene_hash"] == a.hash
    assert golden.load_golden(a, tmp_path).meta["scene_hash"] == a.hash


def _writer(args):
    folder, names, path = args
    fr = Frame.load(path)
    for n in names:
        golden.record_golden(_scene(n), fr, folder)


def test_concurrent_writers_lose_no_entry(tmp_path, ref_of):
    base = _scene("w")
    ref_path = tmp_path / "base.npz"
    ref_of(base).save(ref_path)
    jobs = [(tmp_path / "gold", [f"w{i}-{j}" for j in range(6)], ref_path) for i in range(4)]
    with mp.get_context("spawn").Pool(4) as pool:
        pool.map(_writer, jobs)
    assert len(golden.read_manifest(tmp_path / "gold")) == 24


@pytest.mark.parametrize(
    "damage",
    [
        '{"a": "a.npz"}',
        '{"a": ["a.npz"]}',
        '{"a": {"file": 3, "scene_hash": "x"}}',
        "[" * 5000 + "]" * 5000,
        "null",
    ],
)
def test_a_manifest_of_the_wrong_shape_is_damage_and_golden_repairs_it(tmp_path, ref_of, damage):
    """Before: an entry that is a string or a list crashed (AttributeError) every reader, and
    `sdfbench golden` could not repair it."""
    a, b = _scene("a"), _scene("b", radius=0.5)
    golden.record_golden(a, ref_of(a), tmp_path)
    (tmp_path / "manifest.json").write_text(damage)
    with pytest.raises(golden.DamagedReference, match="sdfbench golden"):
        golden.load_golden(a, tmp_path)
    golden.record_golden(b, ref_of(b), tmp_path)  # the manifest is made anew from the files
    assert set(golden.read_manifest(tmp_path)) == {"a", "b"}
    assert golden.load_golden(a, tmp_path).meta["scene"] == "a"


def test_a_folder_or_fifo_where_golden_files_belong_is_refused_not_hung(tmp_path, ref_of):
    import os

    from sdfbench.errors import InputError

    a = _scene("a")
    golden.record_golden(a, ref_of(a), tmp_path)
    (tmp_path / "a.npz").unlink()
    os.mkfifo(tmp_path / "a.npz")  # a reader that opened it would wait forever
    with pytest.raises(golden.DamagedReference, match="not a regular file"):
        golden.load_golden(a, tmp_path)
    (tmp_path / "a.npz").unlink()
    golden.record_golden(a, ref_of(a), tmp_path)
    (tmp_path / "manifest.json").unlink()
    (tmp_path / "manifest.json").mkdir()
    with pytest.raises(golden.DamagedReference, match="is a folder"):
        golden.load_golden(a, tmp_path)
    with pytest.raises(InputError, match="manifest.json: is not a regular file.*move it away"):
        golden.record_golden(a, ref_of(a), tmp_path)
    (tmp_path / "manifest.json").rmdir()
    (tmp_path / "manifest.json.lock").unlink()
    (tmp_path / "manifest.json.lock").mkdir()
    with pytest.raises(InputError, match="manifest.json.lock: cannot be opened as a lock file"):
        golden.record_golden(a, ref_of(a), tmp_path)


def test_a_changed_reference_file_is_not_used(tmp_path, ref_of, capsys):
    """Before: a golden file replaced by another valid frame of the same scene (a 'better' depth,
    a hand edit) was used as truth silently; the manifest now records each file's SHA-256."""
    a = _scene("a")
    fr = golden.record_golden(a, ref_of(a), tmp_path)
    golden.load_golden(a, tmp_path)  # as written: used
    tampered = Frame(
        fr.depth * 1.01, fr.status, fr.normal, fr.steps, meta=dict(fr.meta), extra=dict(fr.extra)
    )
    tampered.save(tmp_path / "a.npz")
    with pytest.raises(golden.DamagedReference, match="SHA-256 differs.*sdfbench golden a.toml"):
        golden.load_golden(a, tmp_path)


def test_a_damaged_golden_is_replaced_with_a_word(tmp_path, ref_of, capsys, monkeypatch):
    """Before: best_reference built a fresh reference in a damaged golden's place and said nothing."""
    a = _scene("a")
    monkeypatch.setenv("SDFBENCH_CACHE", str(tmp_path / "cache"))
    monkeypatch.setattr(golden.paths, "reference_dirs", lambda: [tmp_path])
    golden.record_golden(a, ref_of(a), tmp_path)
    (tmp_path / "a.npz").write_bytes(b"PK\x03\x04 not a zip")
    frame, kind = golden.best_reference(a, golden.golden_size(a))
    assert kind == "fresh" and frame.hit.any()
    err = capsys.readouterr().err
    assert (
        "warning: golden reference of 'a' is damaged" in err and "building a fresh reference" in err
    )
