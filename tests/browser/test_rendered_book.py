"""The built book in headless Chromium, offline: typeset math, live sliders, a clean console.

Run by ``make browser-test`` (part of ``make test``) after the strict build; builds the book
itself if ``_build/html`` is missing. Skipped, with the reason, when Chromium or its driver is
not installed (``apt-get install chromium chromium-driver``; ``.ci/run`` installs both).
"""

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SITE = ROOT / "_build" / "html"
CHAPTERS = [
    "well_specified",
    "misspecified",
    "control",
    "nonlinear",
    "finite_n_theory",
    "which_predictor",
]
"""The pages of the paper's chapters and of the finite-N theory: pages that are mostly math."""
SLIDERS = {
    "well_specified": 2,
    "misspecified": 2,
    "control": 2,
    "nonlinear": 2,
    "which_predictor": 3,
}
"""The chapters with an explorer and its sliders: a and H (and N for the which-predictor one)."""
PAGES = ["intro", *CHAPTERS, "real_series", "status", "paper_scale"]
CHROMIUM, DRIVER = shutil.which("chromium"), shutil.which("chromedriver")

pytestmark = pytest.mark.skipif(
    CHROMIUM is None or DRIVER is None,
    reason="browser test skipped: chromium and chromedriver not found "
    "(apt-get install chromium chromium-driver)",
)

FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    # No network for the page: every http(s) request goes to a closed local port.
    "--proxy-server=127.0.0.1:9",
    "--window-size=1280,2000",
]

UNTYPESET_MATH = """
const bad = [];
for (const el of document.querySelectorAll('.math')) {
  if (!el.querySelector('mjx-container')) bad.push(el.textContent.slice(0, 60));
}
const walker = document.createTreeWalker(document.body, NodeFilter.SHOW_TEXT);
for (let node = walker.nextNode(); node; node = walker.nextNode()) {
  if (node.parentElement.closest('pre, code, script, style, mjx-container')) continue;
  if (node.textContent.includes('$$')) bad.push(node.textContent.slice(0, 60));
}
return bad;
"""


@pytest.fixture(scope="module")
def site() -> Path:
    if not (SITE / "book" / "intro.html").exists():
        book = [sys.executable, "-m", "jupyter_book", "build", str(ROOT)]
        subprocess.run(book, check=True, cwd=ROOT)
    return SITE


@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for flag in FLAGS:
        options.add_argument(flag)
    options.add_argument(f"--user-data-dir={tmp_path_factory.mktemp('chromium-profile')}")
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(service=Service(DRIVER), options=options)
    driver.set_script_timeout(60)
    driver.execute_cdp_cmd("Network.enable", {})
    driver.execute_cdp_cmd(
        "Network.emulateNetworkConditions",
        {"offline": True, "latency": 0, "downloadThroughput": -1, "uploadThroughput": -1},
    )
    yield driver
    driver.quit()


def _open(browser, site: Path, page: str) -> list:
    """Load a page, wait for MathJax, and return the console entries it produced."""
    browser.get_log("browser")  # drop earlier entries
    browser.get((site / "book" / f"{page}.html").as_uri())
    browser.execute_async_script(
        "const done = arguments[arguments.length - 1];"
        "const wait = () => (window.MathJax && MathJax.startup && MathJax.startup.promise)"
        "  ? MathJax.startup.promise.then(() => done(true)) : setTimeout(wait, 100);"
        "document.querySelector('.math') ? wait() : done(false);"
    )
    return browser.get_log("browser")


@pytest.fixture(scope="module")
def opened(request, browser, site) -> tuple[str, list]:
    """A page (the parameter) loaded once for the tests of that page, with its console entries.

    Module scope groups the tests by page: each chapter is loaded once, for its math test and
    then its slider test, which reads the page before it moves a slider."""
    return request.param, _open(browser, site, request.param)


@pytest.mark.parametrize("opened", PAGES, indirect=True)
def test_math_is_typeset_and_console_clean(browser, opened):
    page, console = opened
    assert browser.execute_script(UNTYPESET_MATH) == []
    if page in ("intro", *CHAPTERS):  # pages that are mostly math
        assert browser.execute_script("return document.querySelectorAll('mjx-container').length")
    errors = [entry for entry in console if entry["level"] == "SEVERE"]
    assert errors == [], errors
    # No widget output is left for a kernel that is not there.
    assert not browser.execute_script(
        "return document.querySelectorAll("
        "'script[type=\"application/vnd.jupyter.widget-view+json\"]').length"
    )


@pytest.mark.parametrize("opened", list(SLIDERS), indirect=True)
def test_sliders_change_the_figure(browser, opened):
    from selenium.webdriver.common.by import By
    from selenium.webdriver.common.keys import Keys

    page, _ = opened
    explorers = browser.find_elements(By.CSS_SELECTOR, ".msbook-explorer")
    assert len(explorers) == 1
    explorer = explorers[0]
    figure = explorer.find_element(By.CSS_SELECTOR, "div.msbook-explorer-figure")
    sliders = explorer.find_elements(By.CSS_SELECTOR, "input.msbook-explorer-slider")
    assert len(sliders) == SLIDERS[page]
    drawn = (
        "return Array.from(arguments[0].querySelectorAll('svg')).map("
        "s => s.querySelectorAll('polyline, circle').length)"
    )
    for slider in sliders:
        browser.execute_script("arguments[0].scrollIntoView({block: 'center'})", slider)
        # The page drew its panels, each with data in it.
        assert browser.execute_script(drawn, figure) and all(browser.execute_script(drawn, figure))
        before = (figure.get_attribute("innerHTML"), explorer.get_attribute("data-selected"))
        at_end = slider.get_attribute("value") == slider.get_attribute("max")
        slider.send_keys(Keys.ARROW_LEFT if at_end else Keys.ARROW_RIGHT)
        after = (figure.get_attribute("innerHTML"), explorer.get_attribute("data-selected"))
        assert after[0] != before[0] and after[1] != before[1]
        assert all(browser.execute_script(drawn, figure))
