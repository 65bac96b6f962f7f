"""The placement sheet (layoutopt.sheet) and ``layoutopt sheet``: pages, fonts, files, errors."""
import dataclasses
import math
import re

import matplotlib.image
import numpy as np
import pytest

from layoutopt import sheet
from layoutopt.commands.body import body_for_layout
from layoutopt.cli import main
from layoutopt.layout_file import write_layout
from layouts import GROUPS, small_layout


@pytest.fixture(scope="module")
def layout(body):
    return small_layout(body, settings={"seed": 3})


@pytest.fixture(scope="module")
def figures(body, layout):
    return sheet.sheet_figures(layout, body, name="test layout")


def _texts(fig):
    out = list(fig.texts)
    for ax in fig.axes:
        out += list(ax.texts)
    return out


def pdf_pages(path) -> int:
    return len(re.findall(rb"/Type\s*/Page[^s]", path.read_bytes()))


def test_table_rows_hold_what_the_suit_maker_needs(layout):
    rows = sheet.table_rows(layout)
    assert len(rows) == layout.n_markers
    assert rows[7][:3] == ("8", "LTHI1", "thigh_l")
    assert rows[7][3] == layout.descriptions[7] and "hip to knee" in rows[7][3]
    assert [float(v) for v in rows[7][4:7]] == pytest.approx(layout.positions[7], abs=0.051)
    assert rows[7][7] == "14"


def test_labels_do_not_overlap_when_there_is_room():
    points = np.array([[50.0, 50.0], [56.0, 50.0], [50.0, 56.0], [56.0, 56.0]])
    size = np.full((4, 2), [8.0, 5.0])
    offsets = sheet.place_labels(points, 2.0, size, (200, 200))
    centres = points + offsets
    for i in range(4):
        assert np.linalg.norm(offsets[i]) < 12.0  # next to its marker
        for j in range(i):
            gap = np.abs(centres[i] - centres[j]) - size[i]
            assert (gap >= -1e-9).any(), (i, j)  # boxes apart in x or in y


def test_pages_are_landscape_a4_and_every_font_is_legible(figures, layout):
    n_table = 1
    assert len(figures) == 1 + math.ceil(len(GROUPS) / sheet.GROUPS_PER_PAGE) + n_table
    for fig in figures:
        assert tuple(np.round(fig.get_size_inches() * 25.4, 1)) == (297.0, 210.0)
        sizes = [t.get_fontsize() for t in _texts(fig) if t.get_text().strip()]
        assert sizes and min(sizes) >= sheet.MIN_FONT_PT
    page1 = {t.get_text() for t in _texts(figures[0])}
    assert {"front", "back"} <= page1 and any(t.startswith("left side") for t in page1)
    assert "test layout" in page1
    numbers = [t for t in page1 if t.isdigit()]
    assert set(numbers) <= {str(k) for k in range(1, layout.n_markers + 1)}
    assert {"4", "6"} <= set(numbers) and "7" in numbers  # thorax front markers on the front and back markers on the back
    close = " ".join(t.get_text() for t in _texts(figures[1]))
    assert "thigh_l: markers 8–10" in close and "LTHI3" in close
    table = " ".join(t.get_text() for t in _texts(figures[-1]))
    assert "Where to put it" in table and layout.descriptions[0].split(":")[0] in table


def test_a_long_table_is_split_over_pages(layout):
    long = dataclasses.replace(layout, descriptions=tuple("lorem ipsum dolor " * 60 for _ in layout.names))
    pages = sheet._table_pages("a4", long, 30.0)
    assert len(pages) > 1
    assert [row[0] for page in pages for row, _ in page] == [str(k) for k in range(1, layout.n_markers + 1)]
    assert len(sheet._table_pages("a4", layout, 30.0)) == 1


@pytest.mark.render
def test_make_sheet_writes_a_multipage_pdf_and_pngs(body, layout, tmp_path):
    pdf = sheet.make_sheet(layout, body, tmp_path / "s.pdf", paper="letter")
    assert pdf.read_bytes()[:5] == b"%PDF-" and pdf_pages(pdf) == 3
    assert b"MediaBox [ 0 0 792 612 ]" in pdf.read_bytes()  # US Letter, landscape
    first = sheet.make_sheet(layout, body, tmp_path / "p1.png", png_pages="first", dpi=60)
    image = matplotlib.image.imread(first)
    assert image.shape[:2] == (int(210 / 25.4 * 60), int(297 / 25.4 * 60))
    assert image[..., :3].std() > 0.1


def test_bad_sheet_requests_are_named(body, layout, tmp_path):
    with pytest.raises(sheet.SheetError, match=r"path: expected a \.pdf or \.png file, got '.*s\.jpg'"):
        sheet.make_sheet(layout, body, tmp_path / "s.jpg")
    with pytest.raises(sheet.SheetError, match=r"paper: expected one of \['a4', 'letter'\], got 'a3'"):
        sheet.make_sheet(layout, body, tmp_path / "s.pdf", paper="a3")
    with pytest.raises(sheet.SheetError, match=r"png_pages: expected 'all' or 'first', got 'two'"):
        sheet.make_sheet(layout, body, tmp_path / "s.png", png_pages="two")


@pytest.mark.render
def test_sheet_command_makes_a_stacked_png(layout, tmp_path, capsys):
    path = write_layout(tmp_path / "l.yaml", layout)
    out = tmp_path / "sheet.png"
    assert main(["sheet", str(path), "--out", str(out), "--dpi", "40", "--body-views", "front", "left"]) == 0
    assert capsys.readouterr().out.strip() == f"wrote {out}"
    image = matplotlib.image.imread(out)
    page_h = round(210 / 25.4 * 40)
    assert image.shape[0] >= 3 * page_h  # three pages stacked


def test_sheet_command_refuses_a_layout_off_its_body(layout, tmp_path, capsys):
    taller = dataclasses.replace(layout, body=dataclasses.replace(layout.body, height_mm=1900.0))
    path = write_layout(tmp_path / "tall.yaml", taller)
    assert main(["sheet", str(path), "--out", str(tmp_path / "x.pdf")]) == 2
    err = capsys.readouterr().err
    assert re.search(r"layoutopt: error: the layout does not sit on the body .* \(1900 mm\): markers\[0\] \(HEAD1\)", err)
    other = dataclasses.replace(layout, body=dataclasses.replace(layout.body, name="scan_07"))
    path = write_layout(tmp_path / "scan.yaml", other)
    assert main(["sheet", str(path), "--out", str(tmp_path / "x.pdf")]) == 2
    assert "designed on 'scan_07'; expected --mesh and --joints" in capsys.readouterr().err
    assert main(["sheet", str(path), "--out", str(tmp_path / "x.svg")]) == 2
    assert "--out: expected a .pdf or .png file, got" in capsys.readouterr().err


def test_body_for_layout_rebuilds_the_scaled_default_body(body, layout):
    assert body_for_layout(layout).height_mm == pytest.approx(body.height_mm)
