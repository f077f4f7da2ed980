"""``somgen browse``: the static site of a small dataset, checked in a real headless browser (Debian's chromium,
driven by Playwright): every page loads with no console error and every image resolves."""
from __future__ import annotations

import re
import shutil
from pathlib import Path

import pytest

from cli_helpers import run_cli
from somgen import build_som, make_episodes, manipulate, run_agent
from somgen.browse import browse
from somgen.evaluation.run import evaluate
from somgen.scene.synth import synth_house
from somgen.som.io import read_som

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("data")
    synth_house(seed=5, out=root / "scene" / "house.glb")
    soms = root / "soms"
    build_som(root / "scene" / "house.glb", soms, progress=False, lattice_step=1.0, width=48, height=48)
    som = next(soms.glob("*/floor_0/som.h5"))
    manipulate(som, variants=3, seed=0, progress=False)
    episodes = make_episodes("custom", soms, root / "episodes" / "custom.json.gz", episodes_per_floor=10,
                             progress=False, time_budget=60)
    run_agent(episodes, "frontier", root / "predictions" / "frontier", data_root=soms, progress=False)
    evaluate(None, episodes, root / "evaluation", data_root=soms, runs={"frontier": root / "predictions" / "frontier"},
             progress=False)
    return root, som


@pytest.fixture(scope="module")
def site(dataset, tmp_path_factory):
    root, _ = dataset
    out = tmp_path_factory.mktemp("site")
    return browse(root, out, max_trajectories=2, progress=False)


def check_in_browser(pages: list[Path]) -> dict[str, list[str]]:
    """``{page: problems}``: console errors, page errors, failed requests and images that did not resolve."""
    from playwright.sync_api import sync_playwright

    problems: dict[str, list[str]] = {}
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        for page_path in pages:
            found: list[str] = []
            page = browser.new_page()
            page.on("console", lambda m: found.append(f"console: {m.text}") if m.type == "error" else None)
            page.on("pageerror", lambda e: found.append(f"pageerror: {e}"))
            page.on("requestfailed", lambda r: found.append(f"failed: {r.url}"))
            page.goto(page_path.as_uri())
            page.wait_for_load_state("load")
            broken = page.evaluate("Array.from(document.images).filter(i => !i.complete || i.naturalWidth === 0)"
                                   ".map(i => i.getAttribute('src'))")
            found += [f"image: {src}" for src in broken]
            problems[page_path.name] = found
            page.close()
        browser.close()
    return problems


def test_every_page_loads_without_errors_and_every_image_resolves(site):
    pages = sorted(site.parent.glob("*.html"))
    assert len(pages) == 2  # the index and the one floor
    problems = check_in_browser(pages)
    assert problems == {p.name: [] for p in pages}


def test_a_missing_image_is_caught(site, tmp_path):
    copy = tmp_path / "site"
    shutil.copytree(site.parent, copy)
    next((copy / "img").rglob("variant_01.png")).unlink()
    problems = check_in_browser([next(copy.glob("*floor_0.html"))])
    assert [p for p in next(iter(problems.values())) if p.startswith("image:")] == ["image: img/house/floor_0/variant_01.png"]


def test_floor_page_shows_variants_ops_starts_and_trajectories(dataset, site):
    _, som = dataset
    page = next(site.parent.glob("*floor_0.html")).read_text(encoding="utf-8")
    assert page.count('<div class="card"><h3>variant_') == 3
    for k in range(3):
        ops = read_som(som.parent / f"variant_{k:02d}.h5").variant.ops
        card = page.split(f"<h3>variant_{k:02d}</h3>")[1].split('<div class="card">')[0]
        assert card.count("<tr>") - 1 == len(ops) or (not ops and "no change" in card)
    assert "<h2>10 episode starts</h2>" in page
    assert len(re.findall(r"<h3>frontier: ", page)) == 2


def test_index_lists_floors_and_the_evaluation_table(site):
    index = site.read_text(encoding="utf-8")
    assert 'href="house__floor_0.html"' in index
    assert "<td>frontier</td>" in index and "(10 episodes, x100)" in index


def test_cli_browse_and_errors(dataset, tmp_path, capsys):
    root, _ = dataset
    code, out, _ = run_cli(capsys, "browse", root, "--out", tmp_path / "site")
    assert code == 0 and (tmp_path / "site" / "index.html").is_file() and "index.html" in out
    empty = tmp_path / "empty"
    empty.mkdir()
    code, _, err = run_cli(capsys, "browse", empty, "--out", tmp_path / "s2")
    assert code == 1 and "no SOM found" in err and len(err.strip().splitlines()) == 1
