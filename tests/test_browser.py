"""The report in a real browser (pytest-playwright driving the system Chromium through
`executable_path`: no browser download), built from canned results with `report --from` so that
it takes seconds.  Skips with the optional part's line where Chromium is missing or will not launch (fails under
CI=true, where .ci/run installs it)."""

import pytest
from conftest import ROOT, require

from sdfbench import system
from sdfbench.cli.main import main

pytest.importorskip(
    "playwright", reason="pytest-playwright is not installed (the test extra has it)"
)
require("chromium", module=True)  # before pytest-playwright's session fixtures launch it


@pytest.fixture(scope="session")
def base_url():
    """No base URL: the pages are files.  Defined here, it replaces pytest-playwright 0.10's
    fallback fixture, a method of a plugin object, which pytest 9.2 deprecates
    (PytestRemovedIn10Warning, an error by pyproject's filterwarnings)."""
    return None


@pytest.fixture(scope="session")
def browser_type_launch_args(browser_type_launch_args):
    return {
        **browser_type_launch_args,
        "executable_path": system.chromium(),
        "args": ["--no-sandbox"],
    }


@pytest.fixture(scope="module")
def report_url(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("browser")
    out = tmp / "report"
    import os

    old = os.environ.get("SDFBENCH_CACHE")
    os.environ["SDFBENCH_CACHE"] = str(tmp / "cache")
    try:
        assert (
            main(
                [
                    "report",
                    str(ROOT / "scenes" / "torus.toml"),
                    "--from",
                    str(ROOT / "tests" / "data" / "report"),
                    "--out",
                    str(out),
                ]
            )
            == 0
        )
    finally:
        os.environ.pop("SDFBENCH_CACHE") if old is None else os.environ.__setitem__(
            "SDFBENCH_CACHE", old
        )
    return (out / "index.html").resolve().as_uri()


@pytest.fixture
def opened(page, report_url):
    """The report in a page that records console errors and every request it makes."""
    errors, requests = [], []
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.on("request", lambda r: requests.append(r.url))
    try:
        page.goto(report_url)
    except Exception as e:  # noqa: BLE001 (a browser that will not run here: say so)
        (pytest.fail if system.in_ci() else pytest.skip)(f"Chromium did not load the page: {e}")
    page.wait_for_load_state("load")
    return page, errors, requests


def test_the_verdict_is_visible_without_scrolling(opened):
    page, _, _ = opened
    page.set_viewport_size({"width": 1400, "height": 900})
    v = page.locator("#verdict")
    assert v.is_visible()
    box = v.bounding_box()
    assert box["y"] < 900 and box["y"] + 100 < 900, box  # its heading and first rows above the fold
    assert "torus" in v.inner_text()


def test_no_table_is_wider_than_the_viewport(opened):
    page, _, _ = opened
    page.set_viewport_size({"width": 900, "height": 900})
    widths = page.evaluate(
        "[...document.querySelectorAll('table')].map(t => t.getBoundingClientRect().right)"
    )
    assert widths and max(widths) <= 900, widths
    assert page.evaluate("document.documentElement.scrollWidth") <= 900


def test_no_request_leaves_the_page_and_no_console_error(opened):
    page, errors, requests = opened
    page.wait_for_timeout(200)
    assert all(u.startswith(("file://", "data:")) for u in requests), [
        u for u in requests if not u.startswith("file://")
    ]
    assert not errors, errors
    broken = page.evaluate(
        "[...document.images].filter(i => !i.complete || i.naturalWidth === 0).map(i => i.src)"
    )
    assert not broken, broken


def test_the_matrix_is_above_the_fold_and_opens_its_scene(opened):
    """The accuracy matrix (scene x method, each cell its worst check's outcome) is on the first
    screen at 1400x900; a scene's section starts folded to its headline and a click on a cell
    opens it and brings it into view."""
    page, errors, _ = opened
    page.set_viewport_size({"width": 1400, "height": 900})
    matrix = page.locator("table.matrix")
    box = matrix.bounding_box()
    assert matrix.is_visible() and box["y"] + box["height"] < 900, box
    outcomes = page.eval_on_selector_all(
        "table.matrix td[data-outcome]", "tds => tds.map(t => t.dataset.outcome)"
    )
    assert outcomes and set(outcomes) <= {
        "pass",
        "fail",
        "known limit",
        "cannot judge",
        "not judged",
    }, outcomes
    section = page.locator("details.scene#torus")
    assert section.get_attribute("open") is None and not page.locator("#grid-torus").is_visible()
    page.locator("table.matrix td[data-outcome] a").first.click()
    assert section.get_attribute("open") is not None and page.locator("#grid-torus").is_visible()
    assert section.bounding_box()["y"] < 900 and not errors


def test_the_page_folded_fits_in_twelve_screens(opened):
    page, _, _ = opened
    page.set_viewport_size({"width": 1400, "height": 900})
    page.evaluate("document.querySelectorAll('details').forEach(d => d.open = false)")
    assert page.evaluate("document.documentElement.scrollHeight") <= 12 * 900


def _open(page, scene="torus"):
    page.evaluate(f"document.getElementById('{scene}').open = true")


def test_clicking_a_thumbnail_enlarges_it(opened):
    page, errors, _ = opened
    page.set_viewport_size({"width": 1400, "height": 900})
    _open(page)
    thumb = page.locator(".grid img").nth(3)
    thumb.scroll_into_view_if_needed()
    small = thumb.bounding_box()["width"]
    thumb.click()
    zoom = page.locator("#zoom")
    assert zoom.is_visible()
    big = zoom.locator("img")
    assert big.get_attribute("src") == thumb.get_attribute("src")
    assert big.bounding_box()["width"] > 2 * small
    zoom.click()
    assert not zoom.is_visible() and not errors


def test_the_flip_shows_the_reference_and_back(opened):
    page, errors, _ = opened
    _open(page)
    button = page.locator("button.flip").first
    img = page.locator("img.flippable").first
    own, ref = img.get_attribute("data-test"), img.get_attribute("data-ref")
    assert own != ref and img.get_attribute("src") == own
    button.click()
    assert img.get_attribute("src") == ref
    assert page.evaluate("(i) => i.complete && i.naturalWidth > 0", img.element_handle())
    button.click()
    assert img.get_attribute("src") == own and not errors
