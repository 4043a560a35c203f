"""The run report (NAME_report.html): its numbers against closed forms, its figures (opened in a real browser
where one is installed), the resolution study, and what [report] refuses."""
import html.parser
import json
import pathlib
import shutil
import struct
import subprocess

import numpy as np
import pytest

from sphbc import case as casefile
from sphbc import cli

pytest.importorskip("matplotlib")

WALL = """
name = "wall"
[geometry]
type = "bodies"
[geometry.bodies.brick]
type = "box"
lower = [0.0, 0.0]
upper = [0.10, 0.05]
dx = 0.005
[geometry.bodies.insulation]
type = "box"
lower = [0.10, 0.0]
upper = [0.15, 0.05]
dx = 0.005
[material]
conductivity = { brick = 0.7, insulation = 0.04 }
[interfaces."brick|insulation"]
R = 0.05
[boundary.xmin]
type = "robin"
h = 8.0
T_inf = 20.0
[boundary.xmax]
type = "robin"
h = 25.0
T_inf = 0.0
[boundary.ymin]
type = "neumann"
q = 0.0
[boundary.ymax]
type = "neumann"
q = 0.0
[time]
steady = true
[quantities]
inside = "xmin"
outside = "xmax"
surface = "xmin"
[report]
resolutions = [0.01, 0.005]
"""
FLUX = 20.0 / (1 / 8 + 0.1 / 0.7 + 0.05 + 0.05 / 0.04 + 1 / 25)      # W/m2: the resistances in series
HEIGHT = 0.05


class Page(html.parser.HTMLParser):
    """The page's images, its tables as lists of rows of cell texts, and a check that every element closes."""
    VOID = {"meta", "img", "br", "hr", "link"}

    def __init__(self, text):
        super().__init__()
        self.open, self.images, self.tables, self.cell = [], [], [], None
        self.feed(text)
        self.close()
        assert not self.open, f"unclosed elements {self.open}"

    def handle_starttag(self, tag, attrs):
        if tag == "img":
            self.images.append(dict(attrs)["src"])
        if tag == "table":
            self.tables.append([])
        if tag == "tr":
            self.tables[-1].append([])
        if tag in ("td", "th"):
            self.cell = ""
        if tag not in self.VOID:
            self.open.append(tag)

    def handle_endtag(self, tag):
        assert self.open and self.open.pop() == tag, f"</{tag}> closes another element"
        if tag in ("td", "th"):
            self.tables[-1][-1].append(self.cell)
            self.cell = None

    def handle_data(self, data):
        if self.cell is not None:
            self.cell += data


def png_size(path):
    """(width, height) from a PNG's header, or AssertionError if it is not a PNG."""
    head = pathlib.Path(path).read_bytes()[:24]
    assert head[:8] == b"\x89PNG\r\n\x1a\n", f"{path} is not a PNG"
    return struct.unpack(">II", head[16:24])


def table(page, first):
    """The rows of the table whose header starts with ``first``, as {first cell: rest}."""
    rows = next(t for t in page.tables if t[0][0] == first)
    return {row[0]: row[1:] for row in rows[1:]}


@pytest.fixture(scope="module")
def wall_report(tmp_path_factory):
    folder = tmp_path_factory.mktemp("report")
    (folder / "wall.toml").write_text(WALL)
    assert cli.main(["run", str(folder / "wall.toml"), "-o", str(folder), "-q"]) == 0
    return folder, Page((folder / "wall_report.html").read_text(encoding="utf-8"))


def test_report_numbers_are_the_closed_form(wall_report):
    """The heat rates, the balance and the quantities the page shows, against the series resistances."""
    _, page = wall_report
    rates = table(page, "tag")
    q = FLUX * HEIGHT
    assert float(rates["xmax"][0]) == pytest.approx(q, rel=1e-5) and float(rates["xmin"][0]) == pytest.approx(-q,
                                                                                                           rel=1e-5)
    assert float(rates["brick|insulation"][0]) == pytest.approx(q, rel=1e-5)
    assert abs(float(table(page, "term")["imbalance"][0])) < 1e-10 * q
    quantities = table(page, "quantity")
    assert float(quantities["thermal coupling coefficient L2D"][0]) == pytest.approx(q / 20.0, rel=1e-5)
    assert float(quantities["minimum temperature on xmin"][0]) == pytest.approx(20.0 - FLUX / 8, rel=1e-5)


def test_resolution_study_rows(wall_report):
    """One row per resolution, with the particles at that dx, each value after the first with its change."""
    _, page = wall_report
    study = next(t for t in page.tables if t[0][0] == "dx (m)")
    assert [float(row[0]) for row in study[1:]] == [0.01, 0.005]
    n = [int(row[1]) for row in study[1:]]
    assert n[0] < n[1]
    flow = [row[2] for row in study[1:]]
    assert float(flow[0]) == pytest.approx(FLUX * HEIGHT, rel=1e-5) and "(" in flow[1] and "(" not in flow[0]


def test_every_figure_is_a_complete_png(wall_report):
    folder, page = wall_report
    assert len(page.images) == 3
    for src in page.images:
        width, height = png_size(folder / src)
        assert width > 300 and height > 150
    assert not list(folder.glob(".*tmp*")), "a temporary file was left behind"


BROWSER = shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")
PROBE = """<!DOCTYPE html><html><body><iframe id="f" src="{page}"></iframe><pre id="r">pending</pre><script>
document.getElementById("f").onload = function () {{
  var d = this.contentDocument, out = [];
  for (var i = 0; i < d.images.length; i++) {{
    var img = d.images[i];
    out.push([img.getAttribute("src"), img.complete, img.naturalWidth, img.naturalHeight]);
  }}
  document.getElementById("r").textContent = JSON.stringify({{title: d.title, images: out,
                                                             tables: d.querySelectorAll("table").length}});
}};
</script></body></html>"""


@pytest.mark.skipif(BROWSER is None, reason="no headless browser (Debian: apt-get install chromium)")
def test_a_real_browser_shows_every_figure(wall_report):
    """Headless Chromium loads the page: every image decoded at its PNG's size, the tables there."""
    folder, page = wall_report
    probe = folder / "probe.html"
    probe.write_text(PROBE.format(page="wall_report.html"))
    dom = subprocess.run([BROWSER, "--headless", "--no-sandbox", "--disable-gpu", "--allow-file-access-from-files",
                          "--virtual-time-budget=10000", "--dump-dom", probe.resolve().as_uri()],
                         capture_output=True, text=True, timeout=120).stdout
    seen = json.loads(html.unescape(dom.split('<pre id="r">')[1].split("</pre>")[0]))
    assert seen["title"] == "wall: sphbc report" and seen["tables"] == len(page.tables)
    assert [src for src, *_ in seen["images"]] == page.images
    for src, complete, width, height in seen["images"]:
        assert complete and (width, height) == png_size(folder / src)


def test_transient_and_3d_reports(tmp_path):
    """A transient run of a 3D two-material bar writes its report (the surface views, arrows in 3D)."""
    text = WALL.replace("[0.0, 0.0]", "[0.0, 0.0, 0.0]").replace("[0.10, 0.05]", "[0.10, 0.05, 0.05]") \
        .replace("[0.10, 0.0]", "[0.10, 0.0, 0.0]").replace("[0.15, 0.05]", "[0.15, 0.05, 0.05]") \
        .replace("dx = 0.005", "dx = 0.0125").replace("steady = true", "t_end = 3600.0") \
        .replace('[quantities]\ninside = "xmin"\noutside = "xmax"\nsurface = "xmin"\n', "") \
        .replace("resolutions = [0.01, 0.005]\n", "")
    text = text.replace('[material]\nconductivity = { brick = 0.7, insulation = 0.04 }',
                        '[material]\nconductivity = { brick = 0.7, insulation = 0.04 }\ndensity = 1000.0\n'
                        'heat_capacity = 1000.0') + '[numerics]\ndt = 600.0\n'
    text = "initial = 10.0\n" + text
    text += "[boundary.zmin]\ntype = \"neumann\"\nq = 0.0\n[boundary.zmax]\ntype = \"neumann\"\nq = 0.0\n"
    (tmp_path / "bar.toml").write_text(text)
    assert cli.main(["run", str(tmp_path / "bar.toml"), "-o", str(tmp_path), "-q"]) == 0
    page = Page((tmp_path / "wall_report.html").read_text(encoding="utf-8"))
    assert len(page.images) == 3 and all(png_size(tmp_path / src)[0] > 300 for src in page.images)
    assert "stored heat change" in table(page, "term")


@pytest.mark.parametrize("change, match", [
    (("steady = true", "t_end = 1.0"), "a study of steady states"),
    (("resolutions = [0.01, 0.005]", "resolutions = [0.01, -0.005]"), "dx > 0"),
    (("resolutions = [0.01, 0.005]", "resolution = [0.01]"), "resolution"),
])
def test_report_table_is_checked(change, match):
    text = WALL.replace(*change)
    if "t_end" in text:
        text = "initial = 0.0\n" + text.replace("conductivity = {", "density = 1.0\nheat_capacity = 1.0\n"
                                                                     "conductivity = {")
        text = text.replace('[quantities]\ninside = "xmin"\noutside = "xmax"\nsurface = "xmin"\n', "")
    with pytest.raises(casefile.CaseError, match=match):
        casefile.Case(casefile.read(text=text))


def test_a_study_needs_a_shape_to_sample(tmp_path):
    import sphbc
    ps = sphbc.geometry.box([0, 0], [1, 1], 0.1)
    np.savez(tmp_path / "p.npz", x=ps.x, volume=ps.volume, boundary=ps.is_boundary, normal=ps.normal,
             tag=np.array([t if t else "" for t in ps.tag], dtype=str), dx=ps.dx)
    text = ('[geometry]\ntype = "file"\npath = "p.npz"\n[material]\nconductivity = 1.0\n[time]\nsteady = true\n'
            + "".join(f'[boundary.{t}]\ntype = "dirichlet"\nvalue = 0.0\n' for t in ("xmin", "xmax", "ymin", "ymax"))
            + "[report]\nresolutions = [0.05]\n")
    (tmp_path / "c.toml").write_text(text)
    with pytest.raises(casefile.CaseError, match="read from a file"):
        casefile.Case(casefile.read(tmp_path / "c.toml"))


def test_a_resolution_the_case_cannot_take_gets_a_row_that_says_why(tmp_path):
    """A study with one resolution too coarse for the wall (no interior particle): the other rows stay, sorted
    coarse to fine, and that one says why."""
    text = WALL.replace("resolutions = [0.01, 0.005]", "resolutions = [0.005, 0.2, 0.01]")
    (tmp_path / "wall.toml").write_text(text)
    assert cli.main(["run", str(tmp_path / "wall.toml"), "-o", str(tmp_path), "-q"]) == 0
    page = Page((tmp_path / "wall_report.html").read_text(encoding="utf-8"))
    study = next(t for t in page.tables if t[0][0] == "dx (m)")
    assert [row[0] for row in study[1:]] == ["0.2", "0.01", "0.005"]
    assert study[1][2].startswith("not solved:") and float(study[2][2]) == pytest.approx(FLUX * HEIGHT, rel=1e-5)


def test_quantities_of_a_1d_case_are_refused():
    text = ('[geometry]\ntype = "line"\nx0 = 0.0\nx1 = 1.0\ndx = 0.1\n[material]\nconductivity = 1.0\n'
            '[boundary.xmin]\ntype = "robin"\nh = 1.0\nT_inf = 1.0\n[boundary.xmax]\ntype = "robin"\nh = 1.0\n'
            'T_inf = 0.0\n[time]\nsteady = true\n[quantities]\ninside = "xmin"\noutside = "xmax"\n')
    with pytest.raises(casefile.CaseError, match="2D sections and 3D details"):
        casefile.Case(casefile.read(text=text))
