"""The package's shape (docs/design.md, "Package layout"): one sub-package per stage, imports only
downward and never in a circle, the ground truth independent of the tracers; the method table and
the kernels agree; the wheel carries its data and finds it without the checkout."""

import ast
import os
import re
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from conftest import ROOT

from sdfbench import frame, methods, paths
from sdfbench.scene import params as P
from sdfbench.scene.camera import CL_LAYOUT, Camera
from sdfbench.trace import programs

PKG = ROOT / "sdfbench"
# The stages in the order of the data flow; a module may import its own stage, the shared leaves
# and the stages ALLOWED names (docs/design.md, Package layout: truth/ never trace/ or codegen/;
# compare/ only leaves).
STAGES = ("scene", "codegen", "trace", "truth", "compare", "bench", "report", "cli")
ALLOWED = {
    "leaf": set(),
    "scene": set(),
    "codegen": {"scene"},
    "trace": {"scene", "codegen"},
    "truth": {"scene"},
    "compare": set(),
    "bench": {"scene", "codegen", "trace", "truth", "compare"},
    "report": {"scene", "codegen", "trace", "truth", "compare", "bench"},
    "cli": {"scene", "codegen", "trace", "truth", "compare", "bench", "report"},
}


def _module(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _stage(module: str) -> str:
    if module in ("sdfbench", "sdfbench.pytest_plugin"):  # the public API and the pytest plugin:
        return "cli"  # entry points on top of every stage
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and parts[1] in STAGES else "leaf"


def _imports(path: Path) -> set[str]:
    """The sdfbench modules `path` imports, at any depth in the file (lazy imports count)."""
    mod = _module(path)
    package = mod if path.name == "__init__.py" else mod.rpartition(".")[0]
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.startswith("sdfbench")}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if not target.startswith("sdfbench"):
                continue
            for a in node.names:  # `from . import x` imports the module x when there is one
                sub = f"{target}.{a.name}"
                out.add(sub if _exists(sub) else target)
    return out


def _exists(module: str) -> bool:
    p = ROOT.joinpath(*module.split("."))
    return p.with_suffix(".py").is_file() or (p / "__init__.py").is_file()


GRAPH = {_module(p): _imports(p) for p in PKG.rglob("*.py")}


def test_every_module_sits_in_a_stage_or_is_a_shared_leaf():
    subpackages = {p.parent.name for p in PKG.glob("*/__init__.py")}
    assert subpackages == set(STAGES), subpackages ^ set(STAGES)


@pytest.mark.parametrize("module", sorted(GRAPH))
def test_imports_go_only_downward(module):
    here = _stage(module)
    for target in GRAPH[module]:
        there = _stage(target)
        if there in (here, "leaf") and not (here == "leaf" and there != "leaf"):
            continue
        assert there in ALLOWED[here], f"{module} ({here}) imports {target} ({there})"


def test_no_import_circles():
    """Depth-first search for a cycle between modules (an edge to one's own package's
    ``__init__`` is not followed: a package re-exporting its modules is not a circle)."""
    done, stack = set(), []

    def visit(m):
        if m in stack:
            pytest.fail("import circle: " + " -> ".join(stack[stack.index(m) :] + [m]))
        if m in done:
            return
        stack.append(m)
        for t in GRAPH.get(m, ()):
            if not m.startswith(t + "."):
                visit(t)
        stack.pop()
        done.add(m)

    for m in sorted(GRAPH):
        visit(m)


def test_no_path_through_the_repository_root():
    """Package data through importlib.resources (sdfbench.paths), never __file__/.. ."""
    for p in PKG.rglob("*.py"):
        text = p.read_text()
        assert not re.search(r"__file__\)?\.(resolve\(\)\.)?parent\.parent", text), p
        assert "Path(__file__)" not in text or p.name == "paths.py", p


# -- the method table and the kernels ----------------------------------------------------------
def _kernel_signatures() -> dict[str, tuple[str, ...]]:
    out = {}
    for f in (PKG / "trace" / "kernels").glob("*.cl"):
        for name, args in re.findall(r"__kernel void (\w+)\(([A-Z_, ]+)\)", f.read_text()):
            out[name] = tuple(a.strip() for a in args.split(","))
    return out


def test_method_table_matches_the_kernels():
    sigs = _kernel_signatures()
    for m in methods.METHODS.values():
        assert set(m.params) <= set(P.PARAMS), m.name
        for b in m.backends.values():  # every backend's files are package data
            for f in b.files + ((b.shader,) if b.shader else ()):
                assert (PKG / "trace" / "kernels" / f).is_file(), (m.name, b.name, f)
        if not m.tracer:
            continue
        if "opencl" not in m.backends:  # a user's raymarcher: GLSL alone
            continue
        ocl = m.backend("opencl")
        assert sigs[ocl.kernel] == ocl.args, (m.name, sigs[ocl.kernel], ocl.args)
        if ocl.packet_kernel:
            assert sigs[ocl.packet_kernel] == ocl.args, (m.name, "packet")
        for g in ocl.args[1:]:  # every parameter its own arguments carry is one the method takes
            assert all(a.param is None or a.param in m.params for a in programs.ARGS[g]), (
                m.name,
                g,
            )
    from sdfbench.trace.grid import SAMPLERS

    for kernel, group in SAMPLERS.values():
        assert sigs[kernel] == ("GRID_ARGS", group)


def test_status_codes_and_camera_layout_have_one_definition():
    header = programs.program_header()
    for code, name in enumerate(frame.STATUS_NAMES):
        assert f"#define ST_{name} {code}\n" in header
        assert getattr(frame, name) == code
    buf = Camera(eye=(1.0, 2.0, 3.0), target=(0.0, 0.0, 0.0), size=(7, 5)).cl_args()
    for name, (off, _n) in CL_LAYOUT.items():
        assert f"#define CAM_{name.upper()} {off}\n" in header
    assert list(buf[CL_LAYOUT["eye"][0] : 3]) == [1.0, 2.0, 3.0] and buf[CL_LAYOUT["w"][0]] == 7
    for f in (PKG / "trace" / "kernels").glob("*.cl"):  # no hand-written copies left in the kernels
        text = f.read_text()
        assert not re.search(r"#define ST_\w+ \d", text) and not re.search(r"cam\[\d+\]", text), (
            f.name
        )


def test_kernel_args_refuse_a_missing_or_extra_value():
    import numpy as np

    with pytest.raises(TypeError, match="missing"):
        programs.kernel_args(("RELAXED_ARGS",), {}, {}, np.float32)
    with pytest.raises(TypeError, match="not in the signature"):
        programs.kernel_args(("RELAXED_ARGS",), {"dt": 1}, {"omega": 1.5}, np.float32)
    assert programs.kernel_args(
        ("RELAXED_ARGS",), {}, {"omega": 1.5, "relax_rule": "planar"}, np.float32
    ) == [np.float32(1.5), np.int32(1)]  # a choice goes as its index


# -- the wheel ---------------------------------------------------------------------------------
# the wheel's tests on one xdist worker: the fixture builds in the checkout's build/ folder, and
# two workers building there at once removed each other's files ("No such file or directory")
ON_THE_WHEEL = pytest.mark.xdist_group("wheel")


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    out = tmp_path_factory.mktemp("wheel")
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "--no-deps",
            "--no-build-isolation",
            "--no-index",
            "-q",
            "-w",
            str(out),
            str(ROOT),
        ],
        capture_output=True,
        text=True,
    )
    if r.returncode != 0:
        pytest.fail(f"building the wheel failed:\n{r.stdout}\n{r.stderr}")
    return next(out.glob("sdfbench-*.whl"))


@ON_THE_WHEEL
def test_wheel_holds_the_data_and_every_subpackage(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    for sc in paths.bundled_scenes():
        assert f"sdfbench/scenes/{sc.name}" in names
    for ref in paths.packaged_references().glob("*.npz"):
        assert f"sdfbench/references/{ref.name}" in names
    assert "sdfbench/references/manifest.json" in names
    for cl in (PKG / "trace" / "kernels").glob("*.cl"):
        assert f"sdfbench/trace/kernels/{cl.name}" in names
    assert "sdfbench/report/templates/report.html" in names
    for init in PKG.rglob("__init__.py"):
        assert init.relative_to(ROOT).as_posix() in names, "a sub-package does not ship"
    # the licence: its SPDX expression in the metadata and its text beside it
    dist_info = next(n.split("/")[0] for n in names if n.endswith(".dist-info/METADATA"))
    metadata = zipfile.ZipFile(wheel).read(f"{dist_info}/METADATA").decode()
    assert "License-Expression: BSD-3-Clause" in metadata.splitlines()
    assert f"{dist_info}/licenses/LICENSE" in names


@ON_THE_WHEEL
def test_installed_wheel_finds_its_data_outside_the_checkout(wheel, tmp_path):
    """Unpacked alone (no checkout on sys.path), from another folder: every location resolves
    inside the installed package, and the bundled scenes load."""
    site = tmp_path / "site"
    zipfile.ZipFile(wheel).extractall(site)
    probe = (
        "import sdfbench, sdfbench.paths as p; "
        "print(p.scenes_dir()); print(p.packaged_references()); print(p.checkout_references()); "
        "print(p.kernel_text('common.cl')[:2]); print(len([sdfbench.load(s) for s in p.bundled_scenes()]))"
    )
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env["PYTHONPATH"] = str(site)
    r = subprocess.run(
        [sys.executable, "-I", "-c", f"import sys; sys.path.insert(0, {str(site)!r}); {probe}"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env=env,
    )
    assert r.returncode == 0, r.stderr
    scenes_dir, refs, checkout, kernel, count = r.stdout.split("\n")[:5]
    assert scenes_dir.startswith(str(site)) and refs.startswith(str(site)), r.stdout
    assert checkout == "None"  # golden writes into the cache there, never into site-packages
    assert kernel == "//" and int(count) == len(paths.bundled_scenes())


# A function a reader can hold at once: from `def` to its last line, docstring and comments in.
MAX_FUNCTION_LINES = 90
# Functions still over it, each to be split by phase; an entry that is no longer over it fails
# the test, so the list only shrinks.
OVER_MAX_TO_SPLIT = {"trace/distance.py:vector_transform", "codegen/emit.py:_function"}


def test_no_function_is_over_90_lines():
    long = {}
    for path in sorted(PKG.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                lines = node.end_lineno - node.lineno + 1
                if lines > MAX_FUNCTION_LINES:
                    long[f"{path.relative_to(PKG).as_posix()}:{node.name}"] = lines
    assert set(long) == OVER_MAX_TO_SPLIT, long
