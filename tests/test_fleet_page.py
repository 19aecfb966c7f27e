"""fleet.html (issue 18): one page for a batch, built from fleet.parquet and mass_history.parquet
only; its facts checked against those tables read by pandas, its links against the folder,
hostile names escaped, and the page in headless Chromium."""

from __future__ import annotations

import shutil
import subprocess
from html.parser import HTMLParser

import pandas as pd
import pytest
import yaml

from .conftest import REPO
from .test_batch import _fleet, _run, _strict_config
from .test_report import _chromium

HOSTILE = '<img src=x onerror=alert(1)>'


class _Page(HTMLParser):
    def __init__(self, text):
        super().__init__()
        self.links, self.sections, self.tags, self.attrs = [], [], [], []
        self.feed(text)

    def handle_starttag(self, tag, attrs):
        d = dict(attrs)
        self.tags.append(tag)
        self.attrs.extend((tag, k) for k, _ in attrs)
        if tag == "a":
            self.links.append(d.get("href"))
        if tag == "section":
            self.sections.append(d.get("id"))


@pytest.fixture(scope="module")
def batch_out(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("fleetpage")
    d = _fleet(tmp, n_good=2)
    odd = d / HOSTILE
    odd.mkdir()
    shutil.copy(REPO / "sample_logs" / "demo_drive.blf", odd / "evening.blf")
    cfg = yaml.safe_load(_strict_config(tmp, "interactive").read_text())
    cfg["vehicle"]["max_gross_kg"] = 1200.0  # below the demo car: every estimate whose interval clears it is an overload
    (tmp / "c.yaml").write_text(yaml.safe_dump(cfg))
    _run("batch", d, "-c", tmp / "c.yaml", "-o", tmp / "out")
    return tmp / "out"


def test_the_page_states_what_the_fleet_tables_hold(batch_out):
    fleet = pd.read_parquet(batch_out / "fleet.parquet")
    hist = pd.read_parquet(batch_out / "mass_history.parquet")
    text = (batch_out / "fleet.html").read_text()
    page = _Page(text)
    assert page.sections == ["summary", "vehicles", "overloads", "failed", "trips"]
    failed = fleet[fleet.status != "ok"]
    assert len(failed) >= 3 and f"{len(failed)} failed" in text
    for reason in failed.error:
        assert reason.split(":")[0] in text  # each failure's reason is on the page
    over = hist[hist["flags"].str.contains("overload")]
    expect = hist[(hist.total_mass_kg - 1.96 * hist.total_mass_std_kg) > 1200.0]
    assert len(over) == len(expect) > 0 and f"{len(over)} overloaded" in text
    assert (hist.limit_kg.dropna() == 1200.0).all()
    ok = fleet[fleet.status == "ok"]
    assert text.count("<svg") == fleet.vehicle.nunique() - (fleet.groupby("vehicle").status.apply(
        lambda s: (s != "ok").all())).sum()  # one history chart per vehicle with an estimate
    for _, r in ok.iterrows():
        assert f"{r.total_mass_kg:.0f}" in text


def test_every_link_opens_a_report_inside_the_folder_and_names_are_escaped(batch_out):
    from urllib.parse import unquote

    text = (batch_out / "fleet.html").read_text()
    page = _Page(text)
    fleet = pd.read_parquet(batch_out / "fleet.parquet")
    assert len(page.links) >= (fleet.status == "ok").sum()
    for href in page.links:
        target = (batch_out / unquote(href)).resolve()
        assert target.is_file() and target.is_relative_to(batch_out.resolve()) and target.name == "report.html"
    assert "<img" not in text and not any(k.startswith("on") for _, k in page.attrs)
    assert page.tags.count("script") == 1


def test_report_fleet_rebuilds_the_page_from_the_tables_alone(batch_out, tmp_path, capsys):
    from .conftest import run_cli

    d = tmp_path / "copy"
    d.mkdir()
    for name in ("fleet.parquet", "mass_history.parquet"):
        shutil.copy(batch_out / name, d / name)
    code, out, err = run_cli(capsys, "report", "--fleet", d)
    assert code == 0, err
    rebuilt = (d / "fleet.html").read_text()
    assert _Page(rebuilt).sections == _Page((batch_out / "fleet.html").read_text()).sections
    assert not _Page(rebuilt).links  # no trip folders here: no link to a report that does not exist
    (d / "mass_history.parquet").unlink()
    code, _, err = run_cli(capsys, "report", "--fleet", d)
    assert code == 3 and "mass_history.parquet: not found" in err


@pytest.mark.skipif(_chromium() is None, reason="headless Chromium not installed (Debian package 'chromium')")
def test_the_fleet_page_runs_in_headless_chromium(batch_out, tmp_path):
    import matplotlib.image as mpimg

    page = (batch_out / "fleet.html").resolve()
    base = [_chromium(), "--headless", "--no-sandbox", "--disable-gpu", "--host-resolver-rules=MAP * ~NOTFOUND",
            "--virtual-time-budget=5000"]
    dom = subprocess.run(base + ["--dump-dom", page.as_uri()], capture_output=True, text=True, timeout=120).stdout
    n_tables = (batch_out / "fleet.html").read_text().count('class="sortable"')
    assert f'data-sortable="{n_tables}"' in dom  # the script ran under the page's CSP
    shot = tmp_path / "shot.png"
    subprocess.run(base + ["--window-size=1300,2000", f"--screenshot={shot}", page.as_uri()], capture_output=True,
                   timeout=120)
    img = mpimg.imread(shot)
    assert img[..., :3].std() > 0.05


def test_max_gross_kg_is_a_vehicle_setting():
    from vehest_cli.config import config_from_dict
    from vehest_cli.errors import ConfigError

    assert config_from_dict({"vehicle": {"preset": "altima", "max_gross_kg": 1900}}).vehicle.max_gross_kg == 1900
    with pytest.raises(ConfigError, match="max_gross_kg"):
        config_from_dict({"vehicle": {"max_gross_kg": -5}})
