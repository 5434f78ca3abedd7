"""The review report in a real browser: headless Chromium driven by Playwright.

For the reports of ``paper`` and ``corrected``: no console errors, no failed
requests and no network request at all (only the file itself is loaded); every
image loads; the traceability links and the result anchors navigate, opening
folded sections; folded sections open on a click; a screenshot is taken. And an
accessibility pass: headings in order (no skipped level), a text alternative on
every image, and WCAG contrast >= 4.5 for the verdict colours, computed from the
colours the browser applied.

Uses Debian's ``chromium`` (``/usr/bin/chromium``, or ``$BALIZA_CHROMIUM``); never
downloads a browser. Without Chromium or Playwright the tests are skipped, with
the reason.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

CHROMIUM = os.environ.get("BALIZA_CHROMIUM") or shutil.which("chromium") or "/usr/bin/chromium"
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]


def _skip_reason() -> str | None:
    if not Path(CHROMIUM).is_file():
        return f"no Chromium at {CHROMIUM} (apt-get install chromium; .ci/run installs it)"
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return "the playwright package is not installed (pip install -e '.[dev]')"
    return None


pytestmark = pytest.mark.skipif(_skip_reason() is not None, reason=str(_skip_reason()))


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        try:
            yield b
        finally:
            b.close()


def _luminance(rgb: tuple[float, ...]) -> float:
    def lin(c: float) -> float:
        c /= 255.0
        return c / 12.92 if c <= 0.04045 else ((c + 0.055) / 1.055) ** 2.4

    r, g, b = (lin(x) for x in rgb[:3])
    return 0.2126 * r + 0.7152 * g + 0.0722 * b


def contrast(fg: tuple[float, ...], bg: tuple[float, ...]) -> float:
    """WCAG 2 contrast ratio of two sRGB colours (0..255)."""
    a, b = sorted((_luminance(fg), _luminance(bg)), reverse=True)
    return (a + 0.05) / (b + 0.05)


def _rgb(css: str) -> tuple[float, ...]:
    inside = css[css.index("(") + 1: css.index(")")]
    return tuple(float(x) for x in inside.replace("/", ",").split(",")[:3])


def test_contrast_formula() -> None:
    assert contrast((0, 0, 0), (255, 255, 255)) == pytest.approx(21.0)
    assert contrast((119, 119, 119), (255, 255, 255)) == pytest.approx(4.48, abs=0.01)


@pytest.mark.parametrize("rules", ["paper", "corrected"])
def test_report_in_chromium(rules: str, browser: Any, built: Callable[[str], Any],
                            tmp_path: Path) -> None:
    review, path = built(rules)
    check_in_browser(browser, path, tmp_path / f"{rules}.png",
                     f"banner-{review.report.verdict.value}")


#: reports built elsewhere (``os.pathsep``-separated paths), checked the same way: e.g.
#: ``BALIZA_REVIEW_HTML=review.html pytest tests/verify/review/test_review_browser.py``
#: after ``baliza report paper -o review.html`` with the default budgets
EXTRA = [p for p in os.environ.get("BALIZA_REVIEW_HTML", "").split(os.pathsep) if p]


@pytest.mark.skipif(not EXTRA, reason="BALIZA_REVIEW_HTML names no report")
@pytest.mark.parametrize("path", EXTRA or ["-"])
def test_given_report_in_chromium(path: str, browser: Any, tmp_path: Path) -> None:
    check_in_browser(browser, Path(path), tmp_path / "given.png", "banner-")


def check_in_browser(browser: Any, path: Path, shot: Path, banner: str) -> None:
    """Every check of the module docstring on the report at ``path``; the screenshot goes
    to ``shot``; ``banner`` is (a prefix of) the verdict banner's class."""
    url = path.resolve().as_uri()
    page = browser.new_page(viewport={"width": 1100, "height": 900})
    console: list[str] = []
    errors: list[str] = []
    requests: list[str] = []
    failed: list[str] = []
    page.on("console", lambda m: console.append(f"{m.type}: {m.text}")
            if m.type in ("error", "warning") else None)
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.on("request", lambda r: requests.append(r.url))
    page.on("requestfailed", lambda r: failed.append(r.url))
    page.goto(url, wait_until="load")

    # every image loads and has a text alternative
    images = page.eval_on_selector_all(
        "img", "els => els.map(e => [e.complete, e.naturalWidth, e.getAttribute('alt')])")
    assert images, "the report has images"
    assert all(ok and w > 0 for ok, w, _ in images), images
    assert all(alt and alt.strip() for _, _, alt in images)
    svgs = page.eval_on_selector_all(
        "svg", "els => els.map(e => [e.getAttribute('role'), "
        "(e.querySelector('title') || {}).textContent || e.getAttribute('aria-label')])")
    assert svgs and all(role == "img" and name for role, name in svgs), svgs

    # headings in order, none skipped
    levels = page.eval_on_selector_all("h1, h2, h3, h4, h5, h6",
                                       "els => els.map(e => Number(e.tagName[1]))")
    assert levels[0] == 1 and levels.count(1) == 1
    for a, b in zip(levels, levels[1:], strict=False):
        assert b <= a + 1, (a, b)

    # contrast of the verdict colours, as the browser applied them
    pairs = page.eval_on_selector_all(
        ".b, .banner",
        "els => els.map(e => { const s = getComputedStyle(e); "
        "return [e.className, s.color, s.backgroundColor]; })")
    seen = set()
    for cls, fg, bg in pairs:
        ratio = contrast(_rgb(fg), _rgb(bg))
        assert ratio >= 4.5, (cls, fg, bg, ratio)
        seen.add(cls.split()[-1])
    assert "b-proved" in seen and any(c.startswith(banner) for c in seen), seen

    # every in-page link has a target
    missing = page.evaluate(
        "() => [...document.querySelectorAll('a[href^=\"#\"]')]"
        ".map(a => a.getAttribute('href').slice(1))"
        ".filter(id => !document.getElementById(id))")
    assert missing == []

    # traceability: every step row's links navigate to the rule lines and the results,
    # opening a folded proof on the way
    rows = page.eval_on_selector_all(
        "#traceability tr[id^='step-']", "els => els.map(e => e.id)")
    assert rows == [f"step-{n}" for n in range(1, 6)]
    folded_opened = 0
    for row in rows:
        links = page.eval_on_selector_all(
            f"#{row} a[href^='#']", "els => els.map(e => e.getAttribute('href'))")
        assert any(h.startswith("#L") for h in links) and any(h.startswith("#r") for h in links)
        for href in (next(h for h in links if h.startswith("#L")),
                     *[h for h in links if h.startswith("#r")][-2:]):
            was_folded = page.evaluate(
                "id => !!document.getElementById(id).closest('details:not([open])')", href[1:])
            page.click(f"#{row} a[href='{href}']")
            page.wait_for_function(
                "id => location.hash === '#' + id && "
                "!document.getElementById(id).closest('details:not([open])')", arg=href[1:])
            state = page.evaluate(
                "id => { const el = document.getElementById(id); const r = "
                "el.getBoundingClientRect(); return [!el.closest('details:not([open])'), "
                "r.height > 0, r.top < innerHeight && r.bottom > 0]; }", href[1:])
            assert state == [True, True, True], (row, href, state)
            folded_opened += was_folded
            page.go_back()
    assert folded_opened > 0, "some traceability link led into a folded proof"

    # a result anchor navigates (direct URL with a fragment, into a folded group)
    first_proof = page.eval_on_selector("details.group article", "e => e.id")
    page.goto(f"{url}#{first_proof}", wait_until="load")
    assert page.evaluate("id => document.getElementById(id).closest('details').open",
                         first_proof)

    # folded sections open on a click
    page.goto(url, wait_until="load")
    groups = page.eval_on_selector_all("details.group", "els => els.map(e => e.id)")
    assert groups
    for gid in groups:
        page.click(f"#{gid} > summary")
        assert page.evaluate("id => document.getElementById(id).open", gid)
    badge = page.query_selector(".listing details.badges")
    assert badge is not None
    badge.query_selector("summary").click()
    assert badge.evaluate("e => e.open")

    # the copy button works without errors
    page.click("button.copy")

    page.screenshot(path=str(shot), full_page=False)
    assert shot.stat().st_size > 10_000

    # it prints: on A4, without the navigation and the buttons
    page.emulate_media(media="print")
    assert page.evaluate("() => getComputedStyle(document.querySelector('nav')).display") \
        == "none"
    pdf = page.pdf(format="A4")
    assert pdf.startswith(b"%PDF") and pdf.count(b"/Type /Page") > 3
    page.close()

    assert errors == [] and console == [], (errors, console)
    assert failed == []
    assert set(requests) <= {url} | {u for u in requests if u.startswith("data:")}, requests
