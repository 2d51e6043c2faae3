"""Screenshots of a report in Chromium (Playwright, the system browser): the first screen at
1400x900, the page with everything folded, and one scene opened from the matrix; and the page's
measures (folded height in screens, where the matrix ends, the folder's size).

    python tools/report_screens.py reports/latest --scene blobs --out docs/screens
"""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("report", type=Path, help="a report folder (holding index.html)")
    ap.add_argument("--scene", default="blobs", help="the scene to open from the matrix")
    ap.add_argument("--out", type=Path, default=Path("docs/screens"))
    args = ap.parse_args()
    from playwright.sync_api import sync_playwright

    chromium = next(
        shutil.which(n)
        for n in ("chromium", "chromium-browser", "google-chrome")
        if shutil.which(n)
    )
    args.out.mkdir(parents=True, exist_ok=True)
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=chromium, args=["--no-sandbox"])
        page = browser.new_page(viewport={"width": 1400, "height": 900})
        page.goto((args.report / "index.html").resolve().as_uri())
        page.wait_for_load_state("load")
        page.screenshot(path=str(args.out / "top.png"))
        m = page.locator("table.matrix").bounding_box()
        folded = page.evaluate("document.documentElement.scrollHeight")
        page.screenshot(path=str(args.out / "folded.png"), full_page=True)
        page.locator(f"table.matrix a[data-open='{args.scene}']").first.click()
        page.wait_for_timeout(300)
        page.screenshot(path=str(args.out / "opened.png"))
        browser.close()
    size = sum(f.stat().st_size for f in args.report.rglob("*") if f.is_file())
    print(f"matrix: top {m['y']:.0f} px, bottom {m['y'] + m['height']:.0f} px (viewport 900)")
    print(f"page folded: {folded} px = {folded / 900:.1f} screens of 900")
    print(f"folder: {size / 1e6:.2f} MB in {sum(1 for _ in args.report.rglob('*.png'))} images")
    print(
        f"screenshots: {', '.join(str(args.out / n) for n in ('top.png', 'folded.png', 'opened.png'))}"
    )


if __name__ == "__main__":
    main()
