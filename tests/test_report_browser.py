"""The report's HTML opened in a real headless browser (Debian's chromium, driven by selenium).

Every target row must be displayed, every image decoded (a non-zero natural width) and every
link must lead to an element of the page. Skipped, saying how to get the browser, where
chromium, its driver or selenium is missing.
"""

import shutil

import pytest

from tests.test_report import _experiments

HOW = "the browser test needs chromium and its driver (apt-get install chromium chromium-driver) and selenium " \
      "(pip install '.[test]')"


def _driver():
    try:
        from selenium import webdriver
        from selenium.webdriver.chrome.service import Service
    except ImportError:
        pytest.skip(f"selenium is not installed: {HOW}")
    browser = shutil.which("chromium") or shutil.which("chromium-browser")
    driver = shutil.which("chromedriver")
    if not browser or not driver:
        pytest.skip(f"no chromium or chromedriver on PATH: {HOW}")
    options = webdriver.ChromeOptions()
    options.binary_location = browser
    for flag in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage"):
        options.add_argument(flag)
    return webdriver.Chrome(service=Service(executable_path=driver), options=options)


def test_every_row_image_and_link_renders(tmp_path):
    from ca_river.report.build import build_report
    from ca_river.report.targets import TARGETS

    browser = _driver()
    try:
        html_path, _ = build_report(tmp_path / "out", fast=True, reuse=_experiments(tmp_path / "exp"))
        browser.get(html_path.as_uri())
        rows = browser.find_elements("css selector", "tr.target")
        assert [r.get_attribute("id") for r in rows] == [f"row-{t.id}" for t in TARGETS]
        assert all(r.is_displayed() and r.size["height"] > 0 for r in rows)
        images = browser.find_elements("css selector", "img")
        assert images
        for img in images:
            assert browser.execute_script("return arguments[0].complete && arguments[0].naturalWidth", img) > 0, \
                img.get_attribute("alt")
        links = browser.find_elements("css selector", "a[href]")
        assert links
        for link in links:
            href = link.get_attribute("href")
            anchor = href.split("#", 1)[1]
            assert href.startswith(html_path.as_uri() + "#") and browser.find_elements("id", anchor), href
    finally:
        browser.quit()
