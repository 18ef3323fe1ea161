"""Export and import (eetorch.clinic.export): a patient's bundle from their record into the
clinic's, round trips of every figure and repetition, reports and videos, pseudonyms, bundles
that do not fit refused whole, names with markup escaped on the clinic page, forgetting the
copies, the CSV table and the FHIR bundle (validated with fhir.resources' R4B and R5 models)."""

import csv
import io
import json
import os
import sqlite3
import stat
import subprocess
import sys
import zipfile
from datetime import datetime, timedelta, timezone
from pathlib import Path

import pytest
from helpers import record_session
from test_clinic_record import abduction_summary, stand_summary

from eetorch.clinic import export
from eetorch.clinic.record import Record, session_id_for
from eetorch.errors import InputError

CET = timezone(timedelta(hours=1))
NAME = "Zacharias Quixotic"


def clinic(records, *args):
    """``python -m eetorch.clinic --records RECORDS ARGS`` in a process of its own."""
    return subprocess.run(
        [sys.executable, "-m", "eetorch.clinic", "--records", str(records), *args],
        capture_output=True,
        text=True,
        timeout=120,
    )


def make_record(root: Path, name: str = NAME, *, db: Path | None = None) -> Path:
    """A record of three sessions of ``name`` (two bilateral abductions, a sit-to-stand), each
    analysed into a run folder of its own with the report naming the patient, summary.json,
    angles.csv, repetitions.csv and live.mp4 beside it, and a plan."""
    db = db or root / "patient.sqlite"
    sessions = [
        (datetime(2026, 1, 5, 9, 30, tzinfo=CET), abduction_summary()),
        (datetime(2026, 1, 7, 18, 5, tzinfo=CET), abduction_summary((90.0, 92.0), (60.0, 61.0))),
        (datetime(2026, 1, 8, 7, 45, tzinfo=CET), stand_summary()),
    ]
    with Record.open(db) as rec:
        for k, (started, summ) in enumerate(sessions):
            run = root / "runs" / name.replace("/", "_") / f"session{k}"
            sid = session_id_for(run)
            summ = {**summ, "prescription": {**summ["prescription"], "patient": name}}
            (run / "report.html").write_text(
                f"<!DOCTYPE html>\n<html><head><title>{name}</title></head><body>"
                f"<p>Patient: {name}. {summ['count']} repetitions.</p></body></html>\n",
                encoding="utf-8",
            )
            (run / "summary.json").write_text(json.dumps(summ), encoding="utf-8")
            (run / "angles.csv").write_text("t_s,angle_deg\n0.0,10.5\n0.04,11.0\n")
            (run / "repetitions.csv").write_text("repetition,side,rom\n1,l,80.0\n")
            (run / "live.mp4").write_bytes(b"\x00\x00\x00\x18ftypmp42" + os.urandom(3000))
            record_session(
                rec,
                sid,
                patient=name,
                started=started,
                summary=summ,
                ended="quit" if k else "end_of_source",
                duration_s=40.0 + k,
                frames=1000 + k,
                run_dir=run,
                report=run / "report.html",
                version="0.1.0",
                config_hash="0123456789abcdef",
                input=str(root / "videos" / name / f"clip{k}.mp4"),
            )
        rec.set_plan(
            name,
            {
                "exercises": [
                    {
                        "exercise": "shoulder_abduction",
                        "times_per_week": 3,
                        "start": "2026-01-05",
                        "sets": 2,
                        "repetitions": 10,
                        "target": 90.0,
                    },  # fmt: skip
                    {"exercise": "sit_to_stand", "frequency": "daily", "start": "2026-01-05"},
                ]
            },
        )
    return db


def counts(db: Path) -> dict[str, int]:
    """The rows of every table of the record at ``db`` (read with plain sqlite3)."""
    conn = sqlite3.connect(db)
    try:
        return {
            t: conn.execute(f"SELECT COUNT(*) FROM {t}").fetchone()[0]
            for t in ("patients", "sessions", "repetitions", "plans")
        }
    finally:
        conn.close()


def members(bundle: Path) -> dict[str, bytes]:
    with zipfile.ZipFile(bundle) as zf:
        return {n: zf.read(n) for n in zf.namelist()}


def without_report(rows):
    return [{k: v for k, v in r.items() if k != "report"} for r in rows]


# -- the bundle, out and in ------------------------------------------------------------------


def test_a_bundle_round_trips_into_an_empty_record(tmp_path):
    src = make_record(tmp_path)
    bundle = tmp_path / "out" / "zq.eetorch.zip"
    r = clinic(src, "export", NAME, "--out", str(bundle))
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == f"{bundle}: bundle of {NAME}, 3 sessions, 12 files"
    got = members(bundle)
    with Record.open(src) as rec:
        rows = rec.sessions(NAME)
        plan = rec.plan(NAME)
    assert sorted(got) == sorted(
        ["manifest.json"]
        + [
            f"sessions/{s['id']}/{f}"
            for s in rows
            for f in ("report.html", "summary.json", "angles.csv", "repetitions.csv")
        ]
    )  # no video without --videos
    manifest = json.loads(got["manifest.json"])
    assert (manifest["format"], manifest["format_version"]) == ("eetorch.bundle", 1)
    assert manifest["patient"] == {"label": NAME, "pseudonym": False}
    assert [s["id"] for s in manifest["sessions"]] == [s["id"] for s in rows]

    dst = tmp_path / "clinic" / "records.sqlite"
    r = clinic(dst, "import", str(bundle))
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == f"{bundle}: 3 added, 0 already there, 0 refused"
    with Record.open(dst) as rec:
        copied = rec.sessions(NAME)
        folder = rec.imported_reports(NAME)
        assert [(p["name"], p["n_sessions"]) for p in rec.patients()] == [(NAME, 3)]
        assert without_report(rec.plan(NAME)) == [
            {**it, "source": "zq.eetorch.zip", "set_at": c["set_at"]}
            for it, c in zip(without_report(plan), rec.plan(NAME))
        ]
    # every figure and repetition, the summary and the prescription, as they were
    assert without_report(copied) == without_report(rows)
    assert sum(len(s["repetitions"]) for s in copied) == 3 * 2 + 2 * 2 + 6
    for s, orig in zip(copied, rows):
        report = Path(s["report"])
        assert report.parent.parent == folder and NAME not in str(report)
        src_dir = Path(orig["report"]).parent
        assert report.read_bytes() == export.guard_report((src_dir / "report.html").read_bytes())
        assert (
            report.read_bytes().replace(export.CSP.encode(), b"", 1)
            == (src_dir / "report.html").read_bytes()
        )
        for f in ("summary.json", "angles.csv", "repetitions.csv"):
            assert (report.parent / f).read_bytes() == (src_dir / f).read_bytes(), f
        assert sorted(p.name for p in report.parent.iterdir()) == [
            "angles.csv",
            "repetitions.csv",
            "report.html",
            "summary.json",
        ]
    before = counts(dst)
    again = clinic(dst, "import", str(bundle))
    assert again.returncode == 0, again.stderr
    assert again.stdout.strip() == f"{bundle}: 0 added, 3 already there, 0 refused"
    assert counts(dst) == before == {"patients": 1, "sessions": 3, "repetitions": 16, "plans": 2}


def test_videos_travel_only_when_asked(tmp_path):
    src = make_record(tmp_path)
    bundle = tmp_path / "zq.eetorch.zip"
    r = clinic(src, "export", NAME, "--out", str(bundle), "--videos")
    assert r.returncode == 0, r.stderr
    got = members(bundle)
    videos = sorted(n for n in got if n.endswith(".mp4"))
    with Record.open(src) as rec:
        rows = rec.sessions(NAME)
    assert videos == sorted(f"sessions/{s['id']}/live.mp4" for s in rows)
    for s in rows:
        assert got[f"sessions/{s['id']}/live.mp4"] == (Path(s["run_dir"]) / "live.mp4").read_bytes()
    with Record.open(tmp_path / "clinic.sqlite") as rec:
        assert export.import_bundle(rec, bundle) == (3, 0, 0)
        for s, orig in zip(rec.sessions(NAME), rows):
            mp4 = Path(s["report"]).with_name("live.mp4")
            assert mp4.read_bytes() == (Path(orig["run_dir"]) / "live.mp4").read_bytes()
    for extra, why in (
        (["--pseudonym"], "--videos with --pseudonym: a video shows the patient"),
        (["--csv"], "--videos: only for a bundle, not with --csv"),
    ):
        r = clinic(src, "export", NAME, "--out", str(tmp_path / "v.zip"), "--videos", *extra)
        assert r.returncode == 2 and r.stdout == ""
        assert r.stderr.strip().splitlines() == [f"eetorch.clinic: error: {why}; export it apart"
                                                 if extra == ["--pseudonym"] else
                                                 f"eetorch.clinic: error: {why}"]  # fmt: skip
        assert not (tmp_path / "v.zip").exists()


def test_a_pseudonymous_bundle_holds_no_trace_of_the_name(tmp_path):
    src = make_record(tmp_path)
    with Record.open(src) as rec:
        pseudonym = rec.patients()[0]["pseudonym"]
        rows = rec.sessions(NAME)
    assert all(NAME in (s["run_dir"] + s["input"]) for s in rows)  # the paths hold the name
    assert all(NAME in json.dumps(s["summary"]) for s in rows)
    bundle = tmp_path / "p.eetorch.zip"
    r = clinic(src, "export", NAME, "--out", str(bundle), "--pseudonym")
    assert r.returncode == 0, r.stderr
    got = members(bundle)
    assert len(got) == 13
    for part in (NAME, "Zacharias", "Quixotic"):
        for member, data in got.items():
            assert part.lower().encode() not in data.lower(), (part, member)
            assert part.lower() not in member.lower()
    manifest = json.loads(got["manifest.json"])
    assert manifest["patient"] == {"label": pseudonym, "pseudonym": True}
    for s in manifest["sessions"]:
        for k in ("run_dir", "input", "report"):
            assert "/" not in s[k] and "\\" not in s[k], (k, s[k])
        assert s["summary"]["prescription"]["patient"] == pseudonym
    report = got[f"sessions/{rows[0]['id']}/report.html"].decode()
    assert f"<title>{pseudonym}</title>" in report and f"Patient: {pseudonym}." in report

    with Record.open(tmp_path / "clinic.sqlite") as rec:
        assert export.import_bundle(rec, bundle) == (3, 0, 0)
        assert [p["name"] for p in rec.patients()] == [pseudonym]
        copied = rec.sessions(pseudonym)
    keep = ("count", "rom_mean", "rom_mean_l", "rom_mean_r", "five_stands_s", "repetitions")
    assert [{k: s[k] for k in keep} for s in copied] == [{k: s[k] for k in keep} for s in rows]


def test_a_patient_name_with_markup_is_escaped_on_the_clinic_page(tmp_path):
    from eetorch.clinic.page import build_page

    name = "<script>alert(1)</script>"
    src = make_record(tmp_path, name)
    with Record.open(src) as rec:
        first = rec.sessions(name)[0]
    report = Path(first["report"])  # a report that carries a script of its own
    report.write_text("<script>alert(2)</script><!DOCTYPE html><p>hostile</p>", encoding="utf-8")
    bundle = tmp_path / "markup.eetorch.zip"
    with Record.open(src) as rec:
        export.export_bundle(rec, name, bundle)
    dst = tmp_path / "clinic.sqlite"
    r = clinic(dst, "import", str(bundle))
    assert r.returncode == 0, r.stderr
    with Record.open(dst) as rec:
        assert [p["name"] for p in rec.patients()] == [name]
        copy = Path(rec.session(first["id"])["report"]).read_bytes()
        out = build_page(rec, tmp_path / "site")
    assert copy.startswith(export.CSP.encode())  # before the script: it cannot run
    pages = [out["index"], *out["patients"].values()]
    assert len(pages) == 2
    for page in pages:
        text = page.read_text(encoding="utf-8")
        assert "&lt;script&gt;alert(1)&lt;/script&gt;" in text, page
        assert "<script" not in text.lower(), page


# -- bundles refused -----------------------------------------------------------------------------


def rewrite(bundle: Path, out: Path, *, manifest=None, add=(), drop=(), raw_manifest=None):
    """A copy of ``bundle`` with its manifest changed (``manifest(m)`` edits it in place),
    members added (``(ZipInfo or name, bytes)``) or dropped."""
    with zipfile.ZipFile(bundle) as zf:
        items = [(i, zf.read(i)) for i in zf.infolist() if i.filename not in drop]
    with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as zf:
        for info, data in items:
            if info.filename == "manifest.json":
                m = json.loads(data)
                if manifest is not None:
                    manifest(m)
                data = raw_manifest if raw_manifest is not None else json.dumps(m).encode()
            zf.writestr(info, data)
        for info, data in add:
            zf.writestr(info, data, compress_type=zipfile.ZIP_DEFLATED)
    return out


def _set(path, value):
    def edit(m):
        *head, last = path
        d = m
        for k in head:
            d = d[k]
        if value is KeyError:
            del d[last]
        else:
            d[last] = value

    return edit


def _symlink(name):
    info = zipfile.ZipInfo(name)
    info.external_attr = (stat.S_IFLNK | 0o777) << 16
    return info


def _listed(m, files):
    m["sessions"][0]["files"] += files


@pytest.fixture(scope="module")
def good_bundle(tmp_path_factory):
    root = tmp_path_factory.mktemp("good")
    src = make_record(root)
    with Record.open(src) as rec:
        export.export_bundle(rec, NAME, root / "good.eetorch.zip")
        sid = rec.sessions(NAME)[0]["id"]
    return root / "good.eetorch.zip", sid


REFUSED = {
    "not a zip": (None, "not an eetorch bundle (not a zip file"),
    "a wrong type": (
        lambda sid: dict(manifest=_set(["sessions", 1, "count"], "nine")),
        "manifest.json: sessions[1].count: must be a whole number 0..10000000 or null, got 'nine'",
    ),
    "a member ../evil": (
        lambda sid: dict(add=[("../evil", b"x")]),
        "member '../evil': a path that leaves",
    ),
    "an unknown ending": (
        lambda sid: dict(manifest=_set(["sessions", 0, "ended"], "exploded")),
        "manifest.json: sessions[0].ended: 'exploded' is not one of end_of_source, max_frames",
    ),
    "a newer format": (
        lambda sid: dict(manifest=_set(["format_version"], 2)),
        "manifest.json: format_version: 2 is newer than this eetorch reads (1); update eetorch",
    ),
    "an absolute member": (
        lambda sid: dict(add=[("/etc/evil", b"x")]),
        "member '/etc/evil': an absolute",
    ),
    "a symbolic link": (
        lambda sid: dict(add=[(_symlink(f"sessions/{sid}/angles2.csv"), b"/etc/passwd")]),
        "member 'sessions/{sid}/angles2.csv': a symbolic link",
    ),
    "a zip bomb": (
        lambda sid: dict(
            add=[(f"sessions/{sid}/bomb.csv", bytes(8 * 2**20))],
            manifest=lambda m: _listed(m, ["bomb.csv"]),
        ),  # fmt: skip
        "member 'sessions/{sid}/bomb.csv': 8388608 bytes from",
    ),
    "a member not listed": (
        lambda sid: dict(add=[(f"sessions/{sid}/extra.csv", b"a,b\n")]),
        "member 'sessions/{sid}/extra.csv': not listed in manifest.json",
    ),
    "a member of another name": (
        lambda sid: dict(add=[(f"sessions/{sid}/evil.sh", b"rm -rf /")]),
        "member 'sessions/{sid}/evil.sh': not a member an eetorch bundle has",
    ),
    "a listed file missing": (
        lambda sid: dict(drop=[f"sessions/{sid}/angles.csv"]),
        "manifest.json: sessions[0].files: 'angles.csv' is not in the bundle",
    ),
    "an id that is a path": (
        lambda sid: dict(manifest=_set(["sessions", 0, "id"], "../../x")),
        "manifest.json: sessions[0].id: '../../x' is not an id (letters, digits, _ and -, at most 64)",
    ),
    "a field missing": (
        lambda sid: dict(manifest=_set(["sessions", 2, "unit"], KeyError)),
        "manifest.json: sessions[2]: no unit",
    ),
    "an unknown field": (
        lambda sid: dict(manifest=_set(["sessions", 0, "shell"], "rm")),
        "manifest.json: sessions[0]: unknown fields ['shell']",
    ),
    "a figure out of range": (
        lambda sid: dict(manifest=_set(["sessions", 0, "rom_mean"], 1e9)),
        "manifest.json: sessions[0].rom_mean: must be a number in -10000..10000",
    ),
    "a repetition twice": (
        lambda sid: dict(
            manifest=lambda m: m["sessions"][0]["repetitions"].append(
                dict(m["sessions"][0]["repetitions"][0])
            )
        ),
        "manifest.json: sessions[0].repetitions[6]: side 'l' rep 1 twice",
    ),
    "a start without offset": (
        lambda sid: dict(manifest=_set(["sessions", 0, "started"], "2026-01-05T09:30:00")),
        "manifest.json: sessions[0].started: '2026-01-05T09:30:00' has no UTC offset",
    ),
    "a bad plan": (
        lambda sid: dict(manifest=_set(["plan", 0, "exercise"], "flying")),
        "manifest.json: plan: exercises[0]: exercise: 'flying' is not a catalogue exercise",
    ),
    "a name with a newline": (
        lambda sid: dict(manifest=_set(["patient", "label"], "anna\nbob")),
        "manifest.json: patient.label: 'anna\\nbob' is empty, has spaces at an end or control",
    ),
    "a manifest that is not JSON": (
        lambda sid: dict(raw_manifest=b'{"format": "eetorch.bundle", '),
        "manifest.json: not JSON (Expecting property name",
    ),
    "JSON nested too deep": (
        lambda sid: dict(
            manifest=_set(["sessions", 0, "summary"], json.loads('{"a": ' * 99 + "{}" + "}" * 99))
        ),
        "manifest.json: sessions[0].summary: nested deeper than 32",
    ),
}


@pytest.mark.parametrize("case", list(REFUSED))
def test_a_bundle_that_does_not_fit_is_refused_in_one_line_and_nothing_is_written(
    tmp_path, good_bundle, case
):
    good, sid = good_bundle
    how, expected = REFUSED[case]
    bad = tmp_path / "bad.eetorch.zip"
    if how is None:
        bad.write_text("PK? not really\n")
    else:
        rewrite(good, bad, **how(sid))
    dst = tmp_path / "clinic.sqlite"
    with Record.open(dst) as rec:  # the clinic's record holds a patient already
        rec.add_session({"id": "c1", "patient": "bo", "exercise": "sit_to_stand",
                         "source": "video", "started": "2026-01-02T10:00:00+01:00"})  # fmt: skip
        folder = rec.imported_reports(NAME)
    before = counts(dst)
    r = clinic(dst, "import", str(bad))
    assert r.returncode == 2, (r.stdout, r.stderr)
    assert r.stdout == ""
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith(f"eetorch.clinic: error: {bad}: "), lines[0]
    assert expected.replace("{sid}", sid) in lines[0], lines[0]
    assert counts(dst) == before
    assert not folder.exists() and not folder.parent.exists()
    with Record.open(dst) as rec:  # and the direct call says the same
        with pytest.raises(InputError) as err:
            export.import_bundle(rec, bad)
    assert str(err.value) == lines[0].removeprefix("eetorch.clinic: error: ")


@pytest.mark.parametrize("damage", ["cut short", "a flipped byte"])
def test_a_torn_or_altered_zip_is_refused_in_one_line(tmp_path, good_bundle, damage):
    """A bundle cut short in transfer, or with one byte of a member changed (its CRC then
    fails), is refused whole: nothing of it is imported."""
    good, _ = good_bundle
    data = bytearray(good.read_bytes())
    if damage == "cut short":
        data = data[: len(data) * 2 // 3]
    else:
        with zipfile.ZipFile(good) as zf:
            info = zf.getinfo("manifest.json")
        # the first byte of the manifest's data: after its local header (30 bytes, name, extra)
        head = data[info.header_offset : info.header_offset + 30]
        start = info.header_offset + 30 + int.from_bytes(head[26:28], "little")
        start += int.from_bytes(head[28:30], "little")
        data[start + 5] ^= 0xFF
    bad = tmp_path / "bad.eetorch.zip"
    bad.write_bytes(bytes(data))
    dst = tmp_path / "clinic.sqlite"
    with Record.open(dst):
        pass
    before = counts(dst)
    r = clinic(dst, "import", str(bad))
    assert r.returncode == 2, (r.stdout, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"eetorch.clinic: error: {bad}: "), r.stderr
    assert "Traceback" not in r.stderr and counts(dst) == before


def test_a_good_bundle_rewritten_the_same_way_imports(tmp_path, good_bundle):
    """The refusals above are of their change, not of the rewriting."""
    good, _ = good_bundle
    same = rewrite(good, tmp_path / "same.eetorch.zip")
    with Record.open(tmp_path / "clinic.sqlite") as rec:
        assert export.import_bundle(rec, same) == (3, 0, 0)


def test_a_bundle_over_the_size_limits_is_refused(tmp_path, good_bundle, monkeypatch):
    good, _ = good_bundle
    total = sum(i.file_size for i in zipfile.ZipFile(good).infolist())
    size = good.stat().st_size
    with Record.open(tmp_path / "clinic.sqlite") as rec:
        monkeypatch.setattr(export, "MAX_BYTES", total - 1)
        assert size < total - 1
        with pytest.raises(InputError, match=f"zip: {total} bytes uncompressed, over the"):
            export.import_bundle(rec, good)
        monkeypatch.setattr(export, "MAX_BYTES", size - 1)
        with pytest.raises(InputError, match=f"zip: {size} bytes, over the {size - 1}"):
            export.import_bundle(rec, good)
        assert rec.sessions() == []


# -- forgetting ----------------------------------------------------------------------------------


def test_forget_removes_the_copies_of_the_reports(tmp_path):
    dst = tmp_path / "clinic" / "records.sqlite"
    for name in (NAME, "bo"):
        src = make_record(tmp_path / name.split()[0], name)
        with Record.open(src) as rec:
            export.export_bundle(rec, name, tmp_path / f"{name.split()[0]}.eetorch.zip")
        r = clinic(dst, "import", str(tmp_path / f"{name.split()[0]}.eetorch.zip"))
        assert r.returncode == 0, r.stderr
    with Record.open(dst) as rec:
        mine, bos = rec.imported_reports(NAME), rec.imported_reports("bo")
    assert len(list(mine.rglob("*.*"))) == 12 and len(list(bos.rglob("*.*"))) == 12
    assert mine.parent == bos.parent == dst.parent / "records-reports"
    r = clinic(dst, "forget", NAME)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == f"{NAME}: forgotten (3 sessions erased, 12 report files removed)"
    assert not mine.exists() and len(list(bos.rglob("*.*"))) == 12
    for f in dst.parent.rglob("*"):  # no name left beside the record, in a path or a byte
        assert "Zacharias" not in str(f)
        assert f.is_dir() or b"Zacharias" not in f.read_bytes(), f
    with Record.open(dst) as rec:  # the Python call removes them too
        assert rec.forget("bo") == 3
    assert not bos.exists()


# -- CSV ---------------------------------------------------------------------------------------


def test_the_csv_has_a_row_per_session_with_the_record_s_figures(tmp_path):
    src = make_record(tmp_path)
    out = tmp_path / "zq.csv"
    r = clinic(src, "export", NAME, "--csv", "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == f"{out}: CSV table of {NAME}, 3 sessions"
    table = list(csv.DictReader(io.StringIO(out.read_text(encoding="utf-8"))))
    with Record.open(src) as rec:
        rows = rec.sessions(NAME)
        pseudonym = rec.patients()[0]["pseudonym"]
    assert list(table[0]) == list(export.CSV_COLUMNS)
    assert [(t["date"], t["time"]) for t in table] == [
        ("2026-01-05", "09:30"),
        ("2026-01-07", "18:05"),
        ("2026-01-08", "07:45"),
    ]
    for t, s in zip(table, rows):
        assert (t["patient"], t["exercise"], t["session"]) == (NAME, s["exercise"], s["id"])
        assert int(t["repetitions"]) == s["count"] and int(t["prescribed"]) == s["prescribed"]
        assert (t["unit"], t["ended"]) == (s["unit"], s["ended"])
        assert float(t["rom_mean"]) == pytest.approx(s["rom_mean"], abs=0.005)
        assert float(t["duration_s"]) == s["duration_s"]
    a, _, stand = table
    assert float(a["rom_mean_l"]) == pytest.approx(80.667, abs=0.005)
    assert float(a["rom_mean_r"]) == pytest.approx(70.333, abs=0.005)
    assert float(a["symmetry_pct"]) == pytest.approx(100 * 70.333 / 80.667, abs=0.05)
    assert a["reps_unsure"] == "1"
    assert (stand["unit"], stand["rom_mean_l"], stand["five_stands_s"]) == ("cm", "", "11.80")

    anon = tmp_path / "anon.csv"
    r = clinic(src, "export", NAME, "--csv", "--pseudonym", "--out", str(anon))
    assert r.returncode == 0, r.stderr
    text = anon.read_text(encoding="utf-8")
    assert "zacharias" not in text.lower() and "quixotic" not in text.lower()
    assert [t["patient"] for t in csv.DictReader(io.StringIO(text))] == [pseudonym] * 3

    make_record(tmp_path / "other", "=1+1", db=src)  # a name a spreadsheet would run
    folder = tmp_path / "all"
    r = clinic(src, "export", "--all", "--csv", "--out", str(folder))
    assert r.returncode == 0, r.stderr
    files = {f.name: f for f in folder.iterdir()}
    assert sorted(files) == sorted(export.export_file_name(n, "csv") for n in ("=1+1", NAME))
    other = list(
        csv.DictReader(io.StringIO(files[export.export_file_name("=1+1", "csv")].read_text()))
    )
    assert [t["patient"] for t in other] == ["'=1+1"] * 3


# -- FHIR -----------------------------------------------------------------------------------------


def fhir_export(src, out, *extra):
    r = clinic(src, "export", NAME, "--fhir", "--out", str(out), *extra)
    assert r.returncode == 0, r.stderr
    return json.loads(out.read_text(encoding="utf-8"))


def test_the_fhir_bundle_validates_and_carries_the_record_s_figures_in_ucum(tmp_path):
    from fhir.resources.bundle import Bundle as BundleR5
    from fhir.resources.R4B.bundle import Bundle as BundleR4B

    src = make_record(tmp_path)
    data = fhir_export(src, tmp_path / "zq.fhir.json")
    for model in (BundleR4B, BundleR5):
        parsed = model.model_validate(data)
        assert parsed.type == "collection" and len(parsed.entry) == len(data["entry"])
    with Record.open(src) as rec:
        rows = {s["id"]: s for s in rec.sessions(NAME)}
        pseudonym = rec.patients()[0]["pseudonym"]
    patient, *obs = [e["resource"] for e in data["entry"]]
    assert patient["resourceType"] == "Patient" and patient["name"] == [{"text": NAME}]
    got = {}
    for o in obs:
        assert o["resourceType"] == "Observation" and o["status"] == "final"
        assert o["subject"] == {"reference": data["entry"][0]["fullUrl"]}
        sid = o["identifier"][0]["value"]
        assert o["effectiveDateTime"] == rows[sid]["started"]
        q = o["valueQuantity"]
        assert q["system"] == "http://unitsofmeasure.org"
        got[sid, o["code"]["coding"][0]["code"]] = (q["value"], q["code"])
    a, b, stand = rows.values()
    ab = "shoulder_abduction"
    expected = {}
    for s in (a, b):
        expected[s["id"], f"{ab}.repetitions"] = (s["count"], "1")
        expected[s["id"], f"{ab}.rom_mean.l"] = (s["rom_mean_l"], "deg")
        expected[s["id"], f"{ab}.rom_mean.r"] = (s["rom_mean_r"], "deg")
    expected[stand["id"], "sit_to_stand.repetitions"] = (6, "1")
    expected[stand["id"], "sit_to_stand.rom_mean.both"] = (stand["rom_mean"], "cm")
    expected[stand["id"], "sit_to_stand.five_stands_s"] = (11.8, "s")
    assert got == expected
    assert got[a["id"], f"{ab}.rom_mean.l"][0] == pytest.approx((80.0 + 84.0 + 78.0) / 3)

    ids = lambda d: sorted(e["resource"]["id"] for e in d["entry"])  # noqa: E731
    assert ids(fhir_export(src, tmp_path / "again.json")) == ids(data)  # stable ids

    anon = fhir_export(src, tmp_path / "anon.json", "--pseudonym")
    BundleR4B.model_validate(anon)
    text = (tmp_path / "anon.json").read_text(encoding="utf-8").lower()
    assert "zacharias" not in text and "quixotic" not in text
    patient = anon["entry"][0]["resource"]
    assert "name" not in patient and patient["identifier"][0]["value"] == pseudonym
    assert len(anon["entry"]) == len(data["entry"])


@pytest.mark.parametrize(
    "break_it",
    [
        lambda o: o.pop("status"),
        lambda o: o["valueQuantity"].update(value="ninety"),
        lambda o: o.pop("code"),
    ],
    ids=["no status", "a value not a number", "no code"],
)
def test_fhir_resources_rejects_a_broken_bundle(tmp_path, break_it):
    from fhir.resources.R4B.bundle import Bundle
    from pydantic import ValidationError

    src = make_record(tmp_path)
    data = fhir_export(src, tmp_path / "zq.fhir.json")
    Bundle.model_validate(json.loads(json.dumps(data)))
    break_it(data["entry"][1]["resource"])
    with pytest.raises(ValidationError):
        Bundle.model_validate(data)


# -- the command's refusals and the schema ------------------------------------------------------


def test_an_unknown_patient_or_a_missing_record_is_one_line_and_exit_2(tmp_path):
    src = make_record(tmp_path)
    for args, expected in (
        (["export", "nobody", "--out", "x.zip"], f"{src}: no patient 'nobody'"),
        (["export", "nobody", "--csv", "--out", "x.csv"], f"{src}: no patient 'nobody'"),
        (["export", "nobody", "--fhir", "--out", "x.json"], f"{src}: no patient 'nobody'"),
        (["export", NAME, "--all", "--out", "x"], "export: give PATIENT or --all (not both)"),
        (["export", "--out", "x"], "export: give PATIENT or --all (not both)"),
    ):
        r = clinic(src, *args)
        assert r.returncode == 2 and r.stdout == "", (args, r.stdout)
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith(f"eetorch.clinic: error: {expected}"), lines
    missing = tmp_path / "none.sqlite"
    r = clinic(missing, "export", NAME, "--out", str(tmp_path / "x.zip"))
    assert r.returncode == 2 and not missing.exists()
    assert (
        r.stderr.strip()
        == f"eetorch.clinic: error: {missing}: no such record (nothing has been recorded there)"
    )
    assert not (tmp_path / "x.zip").exists()


def test_an_export_that_the_import_would_refuse_is_refused_first(tmp_path, monkeypatch):
    db = tmp_path / "r.sqlite"
    with Record.open(db) as rec:
        for sid, exercise in (("s1", "arm raise"), ("s2", "head_turn")):
            rec.add_session({"id": sid, "patient": "bo", "exercise": exercise, "source": "video",
                             "started": "2026-01-02T10:00:00+01:00"})  # fmt: skip
        with pytest.raises(InputError) as err:
            export.export_bundle(rec, "bo", tmp_path / "bo.zip")
        assert str(err.value) == (
            f"{tmp_path / 'bo.zip'}: the bundle would be refused on import (manifest.json: "
            "sessions[0].exercise: 'arm raise' is not a name (letters, digits, _, - and ., at "
            "most 100))"
        )
        rec.forget("bo")
        rec.add_session({"id": "s.2", "patient": "bo", "exercise": "head_turn", "source": "video",
                         "started": "2026-01-02T10:00:00+01:00"})  # fmt: skip
        with pytest.raises(InputError, match=r"session 's.2': an id a bundle cannot carry"):
            export.export_bundle(rec, "bo", tmp_path / "bo.zip")
    assert list(tmp_path.glob("bo.zip*")) == [] and list(tmp_path.glob(".bo.zip*")) == []
    src = make_record(tmp_path / "big")
    monkeypatch.setattr(export, "MAX_BYTES", 20_000)
    with Record.open(src) as rec:
        with pytest.raises(InputError, match=r"bytes, over the 20000 a bundle may have \(leave"):
            export.export_bundle(rec, NAME, tmp_path / "big.zip", videos=True)
    assert not (tmp_path / "big.zip").exists()


def test_the_bundle_s_schema_is_the_record_s_columns(tmp_path):
    """A column added to the record must be added to the bundle's schema (or this fails)."""
    src = make_record(tmp_path)
    with Record.open(src) as rec:
        row = rec.sessions(NAME)[0]
    assert set(export.SESSION_FIELDS) == (set(row) - {"patient"}) | {"files"}
    assert set(export.REPETITION_FIELDS) == set(row["repetitions"][0])
    conn = sqlite3.connect(src)
    columns = {r[1] for r in conn.execute("PRAGMA table_info(sessions)")}
    conn.close()
    assert set(export.SESSION_FIELDS) == (columns - {"patient_id"}) | {"repetitions", "files"}


def test_the_folder_of_the_copies_names_no_patient(tmp_path):
    with Record.open(tmp_path / "r.sqlite") as rec:
        a, b = rec.imported_reports(NAME), rec.imported_reports(f" {NAME} ")
        assert a == b and a.parent == tmp_path / "r-reports" and len(a.name) == 16
        assert rec.imported_reports("bo") != a
        assert not a.exists()
