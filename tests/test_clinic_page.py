"""The clinic's static site (eetorch.clinic.page, ``python -m eetorch.clinic page``): the four
flags at their thresholds, a record of three patients written as a site whose every link
resolves inside the folder, whose texts from the record are escaped, which replaces its own
earlier site and refuses any other folder, and which headless Chromium shows without a console
error or a failed load."""

import os
import re
import subprocess
import sys
from datetime import date, datetime, timedelta, timezone
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import unquote, urlparse

import pytest
from helpers import record_session
from system import blank, chromium_exe, chromium_screenshot
from test_clinic_record import abduction_summary, stand_summary

from eetorch.clinic.page import (
    ADHERENCE_MIN,
    MARKER,
    ROM_DROP,
    SIDE_RATIO,
    UNSURE_MAX,
    adherence_flags,
    build_page,
    patient_file,
    rom_drop_flags,
    safe_part,
    side_flags,
    unsure_flags,
)
from eetorch.clinic.record import Record
from eetorch.errors import InputError

CET = timezone(timedelta(hours=1))
TODAY = date(2026, 12, 24)  # a Thursday of ISO week 2026-W52
MARKUP = '<script>alert("x")</script> & Ö'


# -- the flags, pure functions of rows ---------------------------------------------------------


def row(day: int, rom=None, left=None, right=None, count=3, unsure=None, ex="shoulder_abduction"):
    start = datetime(2026, 12, 1, 9, 0, tzinfo=CET) + timedelta(days=day)
    return {
        "exercise": ex,
        "started": start.isoformat(),
        "rom_mean": rom,
        "rom_mean_l": left,
        "rom_mean_r": right,
        "count": count,
        "reps_unsure": unsure,
        "unit": "deg",
    }


def test_rom_drop_is_flagged_from_ten_degrees_within_four_weeks():
    def rows(drop, span_days=10):
        days = [round(k * span_days / 5) for k in range(6)]
        return [row(d, rom=80.0 if k < 3 else 80.0 - drop) for k, d in enumerate(days)]

    assert [f.kind for f in rom_drop_flags(rows(ROM_DROP))] == ["rom_drop"]
    assert rom_drop_flags(rows(ROM_DROP - 0.1)) == []
    assert rom_drop_flags(rows(25.0, span_days=28)) != []  # 28 days apart: within the window
    assert rom_drop_flags(rows(25.0, span_days=29)) == []  # 29: too far apart to compare
    assert rom_drop_flags(rows(25.0)[1:]) == []  # five sessions: not enough
    # a rise is not a drop; the means are of three sessions each, not of the last one
    assert rom_drop_flags(rows(-20.0)) == []
    mixed = [row(k, rom=r) for k, r in enumerate([80, 80, 80, 80, 80, 50])]  # mean drop 10
    assert [f.kind for f in rom_drop_flags(mixed)] == ["rom_drop"]
    # per exercise: six sessions of two exercises are three of each
    two = [row(k, rom=80.0 - 20 * (k >= 3), ex=("a", "b")[k % 2]) for k in range(6)]
    assert rom_drop_flags(two) == []
    text = rom_drop_flags(rows(12.5))[0].text
    assert "down 12.5 deg" in text and "shoulder_abduction" in text


def test_a_side_under_85_percent_of_the_other_is_flagged():
    def rows(ratio):
        return [row(k, left=80.0, right=80.0 * ratio) for k in range(3)]

    assert side_flags(rows(SIDE_RATIO)) == []
    f = side_flags(rows(SIDE_RATIO - 0.01))
    assert [x.kind for x in f] == ["side"] and "the right side reaches 84 % of the left" in f[
        0
    ].text
    assert side_flags(rows(0.5)[:2]) == []  # two sessions: not enough
    # the last three count: an old weak side that recovered is no flag
    old = [row(k, left=80.0, right=40.0) for k in range(3)]
    assert side_flags(old + [row(10 + k, left=80.0, right=78.0) for k in range(3)]) == []
    # one-sided sessions (one side NULL) are not compared
    assert side_flags([row(k, left=80.0) for k in range(3)]) == []


def test_adherence_under_70_percent_is_flagged():
    def adh(done, due):
        return {"week": "2026-W52", "done": done, "due": due, "fraction": done / due, "over": False}

    assert adherence_flags(adh(7, 10)) == []
    assert ADHERENCE_MIN == 0.7
    f = adherence_flags(adh(6, 10))
    assert [x.kind for x in f] == ["adherence"]
    assert "6 of 10 (60 %) in week 2026-W52; the week is not over" in f[0].text
    assert adherence_flags(None) == []  # no plan
    assert adherence_flags({"week": "2026-W52", "done": 0, "due": 0, "fraction": None}) == []


def test_more_than_20_percent_unsure_repetitions_are_flagged():
    assert UNSURE_MAX == 0.2
    assert unsure_flags([row(0, count=5, unsure=1)]) == []  # 20 %: not more than
    f = unsure_flags([row(0, count=10, unsure=3)])
    assert [x.kind for x in f] == ["unsure"] and "3 of 10 repetitions (30 %)" in f[0].text
    # the last session with repetitions decides; one without repetitions is passed over
    assert unsure_flags([row(0, count=4, unsure=4), row(1, count=5, unsure=0)]) == []
    assert unsure_flags([row(0, count=4, unsure=4), row(1, count=0, unsure=0)]) != []
    assert unsure_flags([row(0, count=4, unsure=None)]) == []  # no reliability marks


def test_file_names_are_safe_and_distinct():
    for name in ("anna", MARKUP, "../../etc/passwd", "a b", "a_b", "", "é" * 100):
        f = patient_file(name)
        assert re.fullmatch(r"patient-[A-Za-z0-9_-]+-[0-9a-f]{8}\.html", f), f
    assert patient_file("a b") != patient_file("a_b")
    assert safe_part("s1") == "s1" and safe_part("a/b") != safe_part("a_b")
    assert "/" not in safe_part("../x") and ".." not in safe_part("../x")


# -- a site of a record ------------------------------------------------------------------------


def add(rec, sid, patient, when, summary, run_dir: Path | None, ended="quit"):
    """A session opened and finished as the entry points do; its report written (a small page)
    in ``run_dir`` if given."""
    report = None
    if run_dir is not None:
        run_dir.mkdir(parents=True, exist_ok=True)
        report = run_dir / "report.html"
        report.write_text(f"<!DOCTYPE html><html><body><h1>report {sid}</h1></body></html>")
    record_session(
        rec,
        sid,
        patient=patient,
        started=when,
        summary=summary,
        ended=ended,
        run_dir=run_dir,
        report=report,
    )


@pytest.fixture(scope="module")
def record(tmp_path_factory):
    """Three patients: anna (every flag: her range of motion fell, her right side is weak, she
    missed sessions this week, her last session was unsure), bo (sit-to-stand, a plan kept, no
    flag, one report deleted) and a patient whose name is markup (no plan, one session)."""
    root = tmp_path_factory.mktemp("clinic")
    path = root / "records.sqlite"
    with Record.open(path) as rec:
        rec.set_plan(
            "anna",
            {"exercises": [{"exercise": "shoulder_abduction", "frequency": "daily",
                            "start": "2026-12-01", "sets": 1, "repetitions": 10,
                            "target": 90}]},
        )  # fmt: skip
        for k in range(6):
            left = 90.0 if k < 3 else 75.0
            s = abduction_summary((left,) * 3, (0.7 * left,) * 3, unsure=(1, 2) if k == 5 else ())
            when = datetime(2026, 12, 1 + 4 * k, 9, 30, tzinfo=CET)  # Dec 1 ... Dec 21
            add(rec, f"anna-{k}", "anna", when, s, root / "runs" / f"anna-{k}")
        rec.set_plan(
            "bo",
            {"exercises": [{"exercise": "sit_to_stand", "times_per_week": 2,
                            "start": "2026-12-14"}]},
        )  # fmt: skip
        for k, d in enumerate((15, 17, 21, 23)):
            when = datetime(2026, 12, d, 17, 0, tzinfo=CET)
            add(rec, f"bo-{k}", "bo", when, stand_summary(), root / "runs" / f"bo-{k}")
        add(rec, "x-0", MARKUP, datetime(2026, 12, 22, 8, 0, tzinfo=CET),
            abduction_summary(), root / "runs" / "x-0")  # fmt: skip
    (root / "runs" / "bo-1" / "report.html").unlink()  # a report since deleted
    return path


class Links(HTMLParser):
    """Every href and src of a page, and its text."""

    def __init__(self):
        super().__init__()
        self.refs: list[str] = []
        self.tags: set[str] = set()
        self.text: list[str] = []

    def handle_starttag(self, tag, attrs):
        self.tags.add(tag)
        self.refs += [v for k, v in attrs if k in ("href", "src") and v is not None]

    def handle_data(self, data):
        self.text.append(data)


def parse(page: Path) -> Links:
    p = Links()
    p.feed(page.read_text(encoding="utf-8"))
    return p


def clinic(*args, check=True):
    r = subprocess.run(
        [sys.executable, "-m", "eetorch.clinic", *args],
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])},
        timeout=300,
    )
    if check:
        assert r.returncode == 0, r.stderr
    return r


@pytest.fixture(scope="module")
def site(record, tmp_path_factory):
    out = tmp_path_factory.mktemp("site") / "clinic"
    r = clinic("--records", str(record), "page", "--out", str(out), "--today", TODAY.isoformat())
    return out, r.stdout


def test_the_command_writes_an_index_and_a_page_per_patient(site):
    out, stdout = site
    assert stdout.strip() == (
        f"{out / 'index.html'}: 3 patients, 2 with flags, 10 reports copied, 1 not found"
    )
    pages = sorted(p.name for p in out.glob("patient-*.html"))
    assert pages == sorted(patient_file(n) for n in ("anna", "bo", MARKUP))
    index = parse(out / "index.html")
    text = " ".join(index.text)
    assert "3 patients, 2 with flags" in text
    # anna's row: her four flags; this week (W52, daily: 7 due, the week not over): 1 done
    html = (out / "index.html").read_text(encoding="utf-8")
    anna = html[html.index(patient_file("anna")) :].split("</tr>", 1)[0]
    assert "1 / 7 (14 %)" in anna
    for needle in ("range of motion down 12.8 deg", "right side reaches 70 %", "adherence 1 of 7",
                   "2 of 3 repetitions (67 %)"):  # fmt: skip
        assert needle in anna, needle
    bo = html[html.index(patient_file("bo")) :].split("</tr>", 1)[0]
    assert "2 / 2 (100 %)" in bo and "none" in bo and "2026-12-23 17:00" in bo


def test_every_link_resolves_inside_the_folder_and_nothing_is_fetched(site):
    out, _ = site
    pages = [out / "index.html", *out.glob("patient-*.html")]
    targets = set()
    for page in pages:
        p = parse(page)
        assert not p.tags & {"script", "iframe", "img", "object", "embed"}, page
        for ref in p.refs:
            u = urlparse(ref)
            if u.scheme == "data":
                continue
            assert not u.scheme and not u.netloc and not ref.startswith("/"), (page, ref)
            target = (page.parent / unquote(u.path)).resolve()
            assert target.is_file(), (page, ref)
            assert out.resolve() in target.parents, (page, ref)
            targets.add(target)
    # the copied reports are the sessions' reports, byte for byte; the deleted one is said so
    reports = sorted(out.glob("reports/*/report.html"))
    assert len(reports) == 10 and set(reports) <= {t for t in targets} | set(reports)
    assert {r.resolve() for r in reports} <= targets
    for r in reports:
        assert f"report {r.parent.name}" in r.read_text()
    bo = (out / patient_file("bo")).read_text(encoding="utf-8")
    assert bo.count("report not found") == 1
    assert "five stands (s)" in bo and "11.8" in bo  # the chair-stand outcome, in the table


def test_texts_from_the_record_are_escaped(site):
    out, _ = site
    for page in [out / "index.html", out / patient_file(MARKUP)]:
        html = page.read_text(encoding="utf-8")
        assert "<script" not in html
        assert "&lt;script&gt;alert(&quot;x&quot;)&lt;/script&gt; &amp; Ö" in html
        assert MARKUP in " ".join(parse(page).text)  # read back as text, it is the name


def test_a_patient_page_plots_each_exercise_against_its_target(site):
    out, _ = site
    html = (out / patient_file("anna")).read_text(encoding="utf-8")
    assert html.count("<svg") == 1 and "<h2>shoulder_abduction</h2>" in html
    assert "daily from 2026-12-01, 1 x 10, target 90" in html
    # six sessions, newest first, with both sides' means
    table = html[html.index("<h2>shoulder_abduction</h2>") :]
    dates = re.findall(r"<td>(2026-12-\d\d \d\d:\d\d)</td>", table)
    assert dates == [f"2026-12-{d:02d} 09:30" for d in (21, 17, 13, 9, 5, 1)]
    assert '<td class="n">75.0</td><td class="n">52.5</td>' in table
    bo = (out / patient_file("bo")).read_text(encoding="utf-8")
    assert bo.count("<svg") == 1 and "<h2>sit_to_stand</h2>" in bo
    # the figures' ids do not collide across the page (two figures in one page)
    ids = re.findall(r'\bid="([^"]+)"', html + bo)
    assert len(ids) == len(set(re.findall(r'\bid="([^"]+)"', html))) + len(
        set(re.findall(r'\bid="([^"]+)"', bo))
    )


def test_a_new_site_replaces_its_own_and_refuses_another_folder(record, tmp_path):
    out = tmp_path / "site"
    build_page(Record.open(record), out, today=TODAY)
    assert (out / MARKER).is_file() and (out / patient_file(MARKUP)).is_file()
    # a copy of the record without the markup patient: the page written again drops their file
    copy = tmp_path / "copy.sqlite"
    with Record.open(record) as src, Record.open(copy) as dst:
        dst.add_sessions([src.session(r["id"]) for r in src.sessions() if r["patient"] != MARKUP])
    res = build_page(Record.open(copy), out, today=TODAY)
    assert set(res["patients"]) == {"anna", "bo"}
    assert not (out / patient_file(MARKUP)).exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".site")]  # no leftovers
    # a folder with other files is refused, whole, in one line; its files are untouched
    other = tmp_path / "mine"
    other.mkdir()
    (other / "notes.txt").write_text("mine")
    with pytest.raises(InputError, match="not empty and was not written by `page`"):
        build_page(Record.open(record), other, today=TODAY)
    r = clinic("--records", str(record), "page", "--out", str(other), check=False)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert str(other) in r.stderr and (other / "notes.txt").read_text() == "mine"
    r = clinic("--records", str(record), "page", "--out", str(tmp_path / "x"), "--today",
               "24.12.2026", check=False)  # fmt: skip
    assert r.returncode == 2 and "--today '24.12.2026': not a date" in r.stderr


def test_an_empty_record_is_a_page_that_says_so(tmp_path):
    res = build_page(Record.open(tmp_path / "empty.sqlite"), tmp_path / "site", today=TODAY)
    assert res["patients"] == {} and "The record holds no patients." in res["index"].read_text()


def test_chromium_shows_the_site_without_console_errors(site, tmp_path):
    exe = chromium_exe()
    out, _ = site
    for page in (out / "index.html", out / patient_file("anna"), out / patient_file("bo")):
        png = tmp_path / f"{page.stem}.png"
        msgs = chromium_screenshot(exe, page, png, size="1200,1400")
        assert msgs == [], (page, msgs)
        assert not blank(png), page
    report = next(out.glob("reports/*/report.html"))
    assert chromium_screenshot(exe, report, tmp_path / "report.png") == []
    # the check can fail: the page's policy refuses anything fetched, and Chromium says so
    bad = out / "bad.html"
    html = (out / "index.html").read_text(encoding="utf-8")
    bad.write_text(html.replace("</body>", '<img src="https://example.invalid/x.png"></body>'))
    msgs = chromium_screenshot(exe, bad, tmp_path / "bad.png")
    bad.unlink()
    assert any("Content Security Policy" in m for m in msgs), msgs
