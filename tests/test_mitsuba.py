"""The Mitsuba 3 peer (sdfbench/trace/mitsuba.py): its sdfgrid read in the right axis order and
box, judged against closed forms and the certified reference, the one-line skip where it cannot
run, and PoCL, Dr.Jit's libLLVM and Oclgrind in one process.  Skipped with the reason where
Mitsuba or a libLLVM >= 16 is missing, except under CI=true, where that fails (.ci/run installs
both)."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest
from closed_form import ray_box, ray_sphere
from conftest import ROOT, require

import sdfbench
from sdfbench.compare.metrics import compare
from sdfbench.scene import model as S
from sdfbench.trace import mitsuba as peer


@pytest.fixture(scope="module", autouse=True)
def mitsuba_here():
    require("mitsuba")  # the system part: the package and a libLLVM >= 16
    ok, why = (
        peer.available()
    )  # then Dr.Jit's variant in the worker: it must load where the part is here
    assert ok, why


BOX = {
    "camera": {"eye": [1.5, 1.2, -2.5], "target": [0.1, -0.05, 0.2], "size": [96, 72]},
    "shape": {"type": "box", "half_size": [0.3, 0.5, 0.8], "center": [0.1, -0.05, 0.2]},
}


def test_the_grid_is_read_in_its_axis_order_and_box():
    """A box of three different half sizes off the origin (x and z of the grid differ, so the
    padding runs too): Mitsuba's depth equals the closed form where it hits (the faces are flat,
    so the trilinear interpolant of f is exact there: median error ~0) and it misses only along
    the edges, which the interpolant rounds.  Read in (x, y, z) order instead, the median error
    was 0.33 and a fifth of the hits were lost; cell-centred, the median was -h / 2."""
    sc = S.from_dict(dict(BOX), source="box.toml")
    fr = peer.render_mitsuba(sc, res=64, repeats=1)
    o, d = sc.camera.rays()
    t = ray_box(
        o.reshape(-1, 3),
        d.reshape(-1, 3),
        np.array([-0.2, -0.55, -0.6]),
        np.array([0.4, 0.45, 1.0]),
    )
    t = t.reshape(fr.shape)
    both = fr.hit & np.isfinite(t)
    assert not (fr.hit & ~np.isfinite(t)).any(), "a hit where the box is not"
    assert both.sum() > 0.95 * np.isfinite(t).sum()
    err = fr.depth[both] - t[both]
    h = fr.meta["peer"]["spacing"]
    assert abs(np.median(err)) < 1e-4 * h and np.percentile(np.abs(err), 90) < 0.05 * h
    assert (
        fr.meta["peer"]["grid_shape"][0] == fr.meta["peer"]["grid_shape"][2]
    )  # x and z made equal
    assert np.allclose(np.linalg.norm(fr.normal[fr.hit], axis=-1), 1, atol=1e-3)


@pytest.mark.parametrize("field", ["sampled", "danielsson"])
def test_judged_against_the_certified_reference_like_every_method(scenes, field):
    """The sphere's golden reference: Mitsuba's frame is a Frame like any other (no steps, no
    t_end: stepped-through and stalled are null), its depth error of the order of the grid's
    spacing squared (sampled f) or of the transform's error (Danielsson)."""
    from sdfbench.truth import golden

    sc = scenes["sphere"]
    ref = golden.load_golden(sc)
    fr = peer.render_mitsuba(sc, res=64, mitsuba_field=field, repeats=1)
    m = compare(fr, ref)
    assert m.get("stepped_through") is None and m.get("stalled") is None
    # the Danielsson distance is sample to sample: up to a voxel long near the silhouette, where
    # Mitsuba's root of its interpolant then falls short (0.76% of the pixels here; Table 1's
    # adequacy target is 1%); the sampled f holds f's own zero set
    assert m.get("mask.mismatch_fraction") < (0.002 if field == "sampled" else 0.01)
    o, d = sc.camera.rays()
    t = ray_sphere(o.reshape(-1, 3), d.reshape(-1, 3), np.zeros(3), 1.0).reshape(fr.shape)
    both = fr.hit & np.isfinite(t)
    h = fr.meta["peer"]["spacing"]
    assert (
        np.percentile(np.abs(fr.depth[both] - t[both]), 99)
        < (0.2 if field == "sampled" else 1.5) * h
    )
    assert fr.meta["params"]["mitsuba_field"] == field and fr.meta["timings"]["first_call_ms"] > 0


def test_the_skip_path_is_one_line_with_what_to_install(tmp_path):
    code = (
        "from sdfbench.trace.mitsuba import available; ok, why = available(); print(ok); print(why)"
    )
    env = {**os.environ, "DRJIT_LIBLLVM_PATH": str(tmp_path / "no-such-libLLVM.so")}
    r = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120
    )
    ok, why = r.stdout.strip().splitlines()
    assert ok == "False" and "libllvm19" in why and "sdfbench[peers]" in why, r.stdout + r.stderr


def test_pocl_drjit_and_oclgrind_share_a_process(tmp_path):
    """PoCL's LLVM 14, Dr.Jit's libLLVM 19 and (where installed) Oclgrind's LLVM in one process."""
    from sdfbench.system import oclgrind_icd

    icd = oclgrind_icd()
    vendors = tmp_path / "vendors"
    vendors.mkdir()
    if icd:
        (vendors / "oclgrind.icd").write_text(icd + "\n")
    code = f"""
import sdfbench
from sdfbench import trace
from sdfbench.trace.mitsuba import render_mitsuba
sc = sdfbench.load({str(ROOT / "scenes" / "sphere.toml")!r})
a = trace.render(sc, "sphere", size=(13, 7))
b = render_mitsuba(sc, size=(13, 7), res=32, repeats=1)
c = trace.render(sc, "sphere", size=(13, 7), device="Oclgrind") if {bool(icd)} else a
d = trace.render(sc, "grid", size=(13, 7), res=16)
print(int(a.hit.sum()), int(b.hit.sum()), int(c.hit.sum()), int(d.hit.sum()))
"""
    env = {**os.environ, "OCL_ICD_VENDORS": str(vendors), "SDFBENCH_INLINE_BUILTINS": "0"}
    r = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300
    )
    assert r.returncode == 0, r.stderr[-2000:]
    a, b, c, d = (int(v) for v in r.stdout.split()[-4:])
    assert a == c and abs(a - b) <= 3 and abs(a - d) <= 3 and a > 20


def test_the_command_line_renders_the_peer(tmp_path, capsys):
    from sdfbench.cli.main import main

    out = tmp_path / "m.npz"
    assert (
        main(
            [
                "render",
                "sphere",
                "--method",
                "mitsuba",
                "--res",
                "32",
                "--size",
                "16x12",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    fr = sdfbench.Frame.load(out)
    assert fr.meta["method"] == "mitsuba" and fr.hit.sum() > 50
    capsys.readouterr()
