"""Map files (SPEC 7): round trips, the real maps in ``shared/maps`` and every kind of bad input."""

from __future__ import annotations

import dataclasses
import re
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import SHARED_MAPS
from torchnav.world.domain import SOUTH, default_placement, make_domain
from torchnav.errors import MapFormatError
from torchnav.world.maps import (
    bfs_length,
    format_ascii,
    load,
    load_many,
    parse_ascii,
    read_ascii,
    read_movingai,
    read_pgm,
    read_ros,
    ros_classes,
    write_ascii,
    write_movingai,
    write_ros,
)

MAPS = SHARED_MAPS
needs_maps = pytest.mark.skipif(not MAPS.is_dir(), reason="shared/maps not present")

# From shared/maps/README.md, "Summary": rows x cols, start (row, col), goal (row, col), path len.
README_TABLE = {
    "movingai/room-32-32-4.map": ((32, 32), (0, 17), (31, 15), 51),
    "movingai/room-64-64-8.map": ((64, 64), (0, 34), (63, 31), 74),
    "movingai/room-64-64-16.map": ((64, 64), (0, 36), (63, 31), 74),
    "movingai/maze-32-32-4.map": ((32, 32), (1, 15), (31, 15), 56),
    "movingai/maze-128-128-10.map": ((128, 128), (1, 63), (127, 63), 240),
    "movingai/random-64-64-10.map": ((64, 64), (0, 31), (63, 31), 71),
    "movingai/den312d.map": ((81, 65), (2, 27), (78, 36), 85),
    "movingai/ht_chantry.map": ((141, 162), (4, 85), (135, 73), 207),
    "movingai_crops/8room_000_crop129.map": ((129, 129), (0, 63), (128, 60), 177),
    "movingai_crops/64room_000_crop193.map": ((193, 193), (1, 96), (191, 96), 268),
    "office/willow_garage.map": ((135, 163), (5, 84), (130, 76), 207),
    "office/avz5floor_open.map": ((81, 150), (2, 15), (74, 124), 205),
    "office/ipa_office.map": ((159, 80), (2, 35), (143, 42), 168),
}

HAND = """\
S..#....
.#.#.##.
.#...#..
.####.#.
......#G
"""


def at(path, line=None) -> str:
    """Regex for a MapFormatError message: the ``FILE:LINE: `` prefix, then anything (``.*``)."""
    return re.escape(f"{path}:{line}: " if line is not None else f"{path}: ") + ".*"


def south(d):
    """``d`` with the default heading (formats without a heading read back south)."""
    return dataclasses.replace(d, start_heading=SOUTH)


# --------------------------------------------------------------------------------------------------
# generated domains: random occupancy with an L-shaped corridor carved from start to goal
# --------------------------------------------------------------------------------------------------


@st.composite
def domains(draw):
    H = draw(st.integers(1, 12))
    W = draw(st.integers(2 if H == 1 else 1, 12))
    occ = np.array(draw(st.lists(st.booleans(), min_size=H * W, max_size=H * W)), dtype=bool).reshape(H, W)
    cells = st.tuples(st.integers(0, H - 1), st.integers(0, W - 1))
    start, goal = draw(st.lists(cells, min_size=2, max_size=2, unique=True))
    (r0, c0), (r1, c1) = start, goal
    if draw(st.booleans()):  # rows first, then columns
        occ[min(r0, r1) : max(r0, r1) + 1, c0] = False
        occ[r1, min(c0, c1) : max(c0, c1) + 1] = False
    else:
        occ[r0, min(c0, c1) : max(c0, c1) + 1] = False
        occ[min(r0, r1) : max(r0, r1) + 1, c1] = False
    return make_domain(occ, start, goal, name="hyp", start_heading=draw(st.integers(0, 3)))


HYP = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@HYP
@given(domains())
def test_roundtrip_generated_all_formats(d):
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        write_movingai(d, tmp / "m.map")
        assert read_movingai(tmp / "m.map") == south(d)
        write_ascii(d, tmp / "m.txt")
        assert read_ascii(tmp / "m.txt") == south(d)
        assert parse_ascii(format_ascii(d)) == south(d)
        write_ros(d, tmp / "m.yaml")
        back = read_ros(tmp / "m.yaml")
        assert back == d and back.start_heading == d.start_heading  # ROS keeps the heading too
        assert [load(tmp / f) for f in ("m.map", "m.txt", "m.yaml")] == [south(d), south(d), d]


# --------------------------------------------------------------------------------------------------
# hand-made maps
# --------------------------------------------------------------------------------------------------


def test_parse_ascii_hand_made():
    d = parse_ascii(HAND, name="hand")
    assert d.shape == (5, 8) and d.start == (0, 0) and d.goal == (4, 7) and d.name == "hand"
    assert d.occupied.dtype == bool and d.occupied[0, 3] and not d.occupied[0, 0]
    assert int(d.occupied.sum()) == HAND.count("#")
    assert format_ascii(d) == HAND


def test_ascii_default_placement_crlf_and_blank_trailing_lines(tmp_path):
    text = HAND.replace("S", ".").replace("G", ".")
    p = tmp_path / "plain.ascii"
    p.write_bytes((text.replace("\n", "\r\n") + "\r\n\n  \n").encode())
    d = read_ascii(p)
    assert (d.start, d.goal) == default_placement(d.occupied)
    assert d.name == "plain" and d.source == str(p)
    assert np.array_equal(d.occupied, parse_ascii(HAND).occupied)


def test_movingai_hand_made_files(tmp_path):
    d = parse_ascii(HAND)
    p = tmp_path / "hand.map"
    write_movingai(d, p)
    lines = p.read_text().splitlines()
    assert lines[:4] == ["type octile", "height 5", "width 8", "map"]
    assert lines[4] == "...@...." and len(lines) == 9
    scen = (tmp_path / "hand.map.scen").read_text().splitlines()
    assert scen[0] == "version 1"
    assert scen[1].split("\t") == ["0", "hand.map", "8", "5", "0", "0", "7", "4", str(bfs_length(d.occupied, d.start, d.goal))]
    assert bfs_length(d.occupied, d.start, d.goal) == 15  # along the top, around both walls
    back = read_movingai(p)
    assert back == d and back.name == "hand"


def test_movingai_passable_characters_and_no_scen(tmp_path):
    p = tmp_path / "chars.map"
    p.write_text("type octile\nheight 2\nwidth 5\nmap\n.GS@T\nOW...\n")
    d = read_movingai(p)
    assert d.occupied.tolist() == [[False, False, False, True, True], [True, True, False, False, False]]
    assert (d.start, d.goal) == default_placement(d.occupied)


def test_ros_hand_made_p5_written_and_read(tmp_path):
    d = parse_ascii(HAND)
    y = tmp_path / "office.yaml"
    write_ros(d, y, resolution=0.1, origin=(-1.5, 2.0, 0.0))
    text = y.read_text()
    assert "image: office.pgm" in text and "torchnav_start: [0, 0]" in text and "torchnav_goal: [4, 7]" in text
    values, maxval = read_pgm(tmp_path / "office.pgm")
    assert maxval == 255 and values.shape == (5, 8) and set(np.unique(values)) == {0, 254}
    assert read_ros(y) == d
    # without the torchnav keys: default placement
    y2 = tmp_path / "plain.yaml"
    y2.write_text("\n".join(ln for ln in text.splitlines() if not ln.startswith("torchnav")) + "\n")
    d2 = read_ros(y2)
    assert np.array_equal(d2.occupied, d.occupied) and (d2.start, d2.goal) == default_placement(d.occupied)


def _yaml(tmp_path, image="m.pgm", name="m.yaml", **over):
    keys = dict(image=image, resolution="0.05", origin="[0.0, 0.0, 0.0]", negate="0",
                occupied_thresh="0.65", free_thresh="0.196")
    keys.update(over)
    y = tmp_path / name
    y.write_text("# a comment\n" + "".join(f"{k}: {v}  # note\n" for k, v in keys.items() if v is not None))
    return y


def test_ros_p2_negate_and_classes(tmp_path):
    # p = (255 - v) / 255: 0 -> 1.0 occupied, 254 -> 0.004 free, 205 -> 0.196 unknown, 89 -> 0.651 occupied
    (tmp_path / "m.pgm").write_text("P2\n# ascii\n4 2\n255\n254 254 0 205\n254 # c\n 89 254 254\n")
    values, maxval = read_pgm(tmp_path / "m.pgm")
    assert values.tolist() == [[254, 254, 0, 205], [254, 89, 254, 254]] and maxval == 255
    assert ros_classes(values).tolist() == [[-1, -1, 1, 0], [-1, 1, -1, -1]]
    d = read_ros(_yaml(tmp_path))
    assert d.occupied.tolist() == [[False, False, True, True], [False, True, False, False]]
    # negate = 1: p = v / 255, so dark pixels are free
    assert ros_classes(values, negate=1).tolist() == [[1, 1, -1, 1], [1, 0, 1, 1]]
    dn = read_ros(_yaml(tmp_path, name="n.yaml", negate="1", mode="trinary"))
    assert dn.occupied.tolist() == [[True, True, False, True], [True, True, True, True]]
    assert dn.start == dn.goal == (0, 2)


def test_ros_p5_16bit(tmp_path):
    vals = np.array([[65535, 0], [65535, 65535]], dtype=">u2")
    (tmp_path / "m.pgm").write_bytes(b"P5 2 2 65535\n" + vals.tobytes())
    values, maxval = read_pgm(tmp_path / "m.pgm")
    assert maxval == 65535 and values.tolist() == [[65535, 0], [65535, 65535]]
    assert read_ros(_yaml(tmp_path)).occupied.tolist() == [[False, True], [False, False]]


# --------------------------------------------------------------------------------------------------
# the real maps in shared/maps
# --------------------------------------------------------------------------------------------------


@needs_maps
def test_every_shared_map_loads_and_matches_readme():
    files = sorted(MAPS.glob("*/*.map"))
    assert {f.relative_to(MAPS).as_posix() for f in files} == set(README_TABLE)
    for f, d in zip(files, load_many(files)):
        shape, start, goal, length = README_TABLE[f.relative_to(MAPS).as_posix()]
        assert d.name == f.stem and d.source == str(f)
        assert (d.shape, d.start, d.goal) == (shape, start, goal), f
        assert bfs_length(d.occupied, d.start, d.goal) == length, f  # = the scen's optimal_length
    den = read_movingai(MAPS / "movingai" / "den312d.map")
    assert den.occupied.sum() == 65 * 81 - 2445  # 'T' counts as blocked; one free component of 2445


@needs_maps
def test_load_many_folder_sorted_and_recursive(tmp_path):
    ds = load_many(MAPS / "movingai")
    assert [d.name for d in ds] == sorted(p.stem for p in (MAPS / "movingai").glob("*.map"))
    (tmp_path / "sub").mkdir()
    d = parse_ascii(HAND)
    write_ascii(d, tmp_path / "b.txt")
    write_movingai(d, tmp_path / "a.map")  # also writes a.map.scen, which is not a map
    write_ros(d, tmp_path / "c.yml")  # and c.pgm
    write_ascii(d, tmp_path / "sub" / "a.ascii")
    (tmp_path / "notes.md").write_text("not a map")
    assert [x.source for x in load_many(tmp_path)] == [str(tmp_path / f) for f in ("a.map", "b.txt", "c.yml")]
    deep = load_many([tmp_path], recursive=True)
    assert [x.source for x in deep] == [str(tmp_path / f) for f in ("a.map", "b.txt", "c.yml", "sub/a.ascii")]
    assert all(x == d for x in deep)
    assert len(load_many([tmp_path / "b.txt", tmp_path / "sub"])) == 2


@pytest.fixture(scope="module")
def avz():
    return read_ros(MAPS / "sources" / "avz5floor_open.yaml")


@needs_maps
def test_real_ros_map_avz5floor(avz):
    values, maxval = read_pgm(MAPS / "sources" / "avz5floor_open.pgm")
    assert values.shape == (481, 897) and maxval == 255  # 897 x 481 px
    cls = ros_classes(values)
    # README: 136657 free / 10564 occupied / 284236 unknown px
    assert [(cls == k).sum() for k in (-1, 1, 0)] == [136657, 10564, 284236]
    assert avz.shape == (481, 897) and avz.name == "avz5floor_open"
    assert int((~avz.occupied).sum()) == 136657  # unknown counts as occupied
    # default placement (no torchnav keys): free cells near the top and the bottom of the floor
    assert not avz.occupied[avz.start] and not avz.occupied[avz.goal]
    assert avz.start[0] < 20 and avz.goal[0] > 460


@needs_maps
def test_real_ros_yaml_with_missing_image_names_the_yaml():
    y = MAPS / "sources" / "ipa_office_map.yaml"
    with pytest.raises(MapFormatError, match=at(y, 1) + r"image file .*map\.pgm.* not found"):
        read_ros(y)


# --------------------------------------------------------------------------------------------------
# bad input: Moving AI
# --------------------------------------------------------------------------------------------------

GOOD_MAP = "type octile\nheight 3\nwidth 4\nmap\n....\n.@@.\n....\n"


@pytest.mark.parametrize(
    "text, line, what",
    [
        ("", 1, "missing header .*expected 'type octile'"),
        ("height 3\nwidth 4\nmap\n....\n", 1, "expected 'type octile'"),
        ("type octile\nwidth 4\nheight 3\nmap\n....\n", 2, "expected 'height N'"),
        ("type octile\nheight x\nwidth 4\nmap\n", 2, "bad height 'x' .*positive integer"),
        ("type octile\nheight 3\nwidth 0\nmap\n", 3, "bad width '0'"),
        ("type octile\nheight 3\n", 3, "file ends in the header .*expected 'width N'"),
        ("type octile\nheight 3\nwidth 4\nmop\n....\n", 4, "expected 'map'"),
        ("type octile\nheight 3\nwidth 4\nmap\n....\n....\n", 7, "height 3 in the header but the file has 2 map rows"),
        (GOOD_MAP + "....\n", 8, "height 3 in the header but the file has 4 map rows"),
        ("type octile\nheight 3\nwidth 4\nmap\n....\n...\n....\n", 6, r"row 1 has 3 characters \(expected width 4\)"),
        ("type octile\nheight 2\nwidth 2\nmap\n@@\n@@\n", None, "no free cell"),
    ],
)
def test_bad_movingai_map(tmp_path, text, line, what):
    p = tmp_path / "bad.map"
    p.write_text(text)
    with pytest.raises(MapFormatError, match=at(p, line) + what):
        read_movingai(p)


@pytest.mark.parametrize(
    "scen, line, what",
    [
        ("0\tx.map\t4\t3\t0\t0\t3\t2\t5\n", 1, "missing 'version 1'"),
        ("version 1\n", 2, "no scenario line"),
        ("version 1\n0\tx.map\t4\t3\t0\t0\t3\t2\n", 2, "has 8 columns .*bucket map width height"),
        ("version 1\n\n0 x.map 4 3 0 a 3 2 5\n", 3, "start_y 'a' is not an integer"),
        ("version 1\n0\tx.map\t4\t3\t0\t0\t3\t2\tnan?\n", 2, "optimal_length 'nan\\?' is not a number"),
        ("version 1\n0\tx.map\t3\t4\t0\t0\t2\t3\t5\n", 2, "width 3 height 4 but the map is 4 wide, 3 high"),
        ("version 1\n0\tx.map\t4\t3\t4\t0\t3\t2\t5\n", 2, r"start \(x 4, y 0\) is off the 4 x 3"),
        ("version 1\n0\tx.map\t4\t3\t0\t0\t1\t1\t5\n", 2, r"goal \(x 1, y 1\) = \(row 1, col 1\) is on an obstacle"),
    ],
)
def test_bad_scen(tmp_path, scen, line, what):
    p = tmp_path / "x.map"
    p.write_text(GOOD_MAP)
    s = tmp_path / "x.map.scen"
    s.write_text(scen)
    with pytest.raises(MapFormatError, match=at(s, line) + what):
        read_movingai(p)


def test_scen_unreachable_goal_names_scen_line_and_map(tmp_path):
    p = tmp_path / "x.map"
    p.write_text("type octile\nheight 3\nwidth 3\nmap\n.@.\n.@.\n.@.\n")
    s = tmp_path / "x.map.scen"
    s.write_text("version 1\n0\tx.map\t3\t3\t0\t0\t2\t2\t0\n")
    with pytest.raises(MapFormatError, match=at(s, 2) + f"for map {re.escape(str(p))}: goal .* unreachable"):
        read_movingai(p)


# --------------------------------------------------------------------------------------------------
# bad input: ASCII
# --------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "text, line, what",
    [
        ("", 1, "empty map"),
        ("\n\n", 1, "empty map"),
        ("S..\n.x.\n..G\n", 2, r"unknown character 'x' at col 1 \(expected '#', '.', 'S' or 'G'\)"),
        ("S..\n..\n..G\n", 2, r"row 1 has 2 characters \(expected 3"),
        ("S..\n\n..G\n", 2, r"row 1 has 0 characters"),
        ("S..\n...\n...\n", 1, r"0 'G' \(goal\) cells \(none\); expected exactly one 'S' and one 'G'"),
        ("...\n...\n..G\n", 3, r"0 'S' \(start\) cells"),
        ("S..\n..S\n..G\n", 2, r"2 'S' \(start\) cells \(line 1 col 0, line 2 col 2\)"),
        ("S..\n.G.\n..G\n", 3, r"2 'G' \(goal\) cells"),
        ("###\n###\n", None, "no free cell"),
        ("S#.\n.#.\n.#G\n", None, r"goal \(row 2, col 2\) is unreachable from start \(row 0, col 0\)"),
    ],
)
def test_bad_ascii(tmp_path, text, line, what):
    p = tmp_path / "bad.txt"
    p.write_text(text)
    with pytest.raises(MapFormatError, match=at(p, line) + what):
        read_ascii(p)
    with pytest.raises(MapFormatError, match=at("nb", line) + what):
        parse_ascii(text, name="nb")


def test_write_ascii_refuses_start_equal_goal():
    d = make_domain(np.zeros((2, 2), bool), (0, 0), (0, 0))
    with pytest.raises(ValueError, match="start == goal"):
        format_ascii(d)


# --------------------------------------------------------------------------------------------------
# bad input: ROS YAML + PGM
# --------------------------------------------------------------------------------------------------


def _pgm(tmp_path, data: bytes, name="m.pgm"):
    (tmp_path / name).write_bytes(data)


GOOD_P5 = b"P5\n3 2\n255\n" + bytes([254] * 6)


@pytest.mark.parametrize(
    "data, line, what",
    [
        (b"P6\n3 2\n255\n" + bytes(18), 1, r"bad PGM magic b'P6' \(expected b'P5' binary or b'P2' ASCII PGM\)"),
        (b"", 1, "bad PGM magic"),
        (b"P5\n3 2\n", 3, "PGM header ends early"),
        (b"P5\n3 x\n255\n", 2, "bad PGM height b'x'"),
        (b"P5\n# c\n3 2\n255\n" + bytes([254] * 5), 4, r"PGM data has 5 bytes \(expected 6 = 3 x 2 x 1"),
        (b"P2\n3 2\n255\n254 254 254\n254 254\n", 3, r"PGM has 5 pixel values \(expected 6 = 3 x 2"),
        (b"P2\n3 2\n255\n254 254 254\n254 2x4 254\n", 5, "bad PGM pixel value b'2x4'"),
        (b"P2\n3 2\n100\n0 0 0\n0 0 101\n", 3, "PGM pixel value 101 exceeds maxval 100"),
    ],
)
def test_bad_pgm(tmp_path, data, line, what):
    _pgm(tmp_path, data)
    pgm = tmp_path / "m.pgm"
    with pytest.raises(MapFormatError, match=at(pgm, line) + what):
        read_ros(_yaml(tmp_path))


@pytest.mark.parametrize(
    "over, line, what",
    [
        (dict(image=None), None, r"missing key\(s\) image \(expected all of image, resolution, origin"),
        (dict(negate=None, free_thresh=None), None, r"missing key\(s\) negate, free_thresh"),
        (dict(resolution="fast"), 3, r"resolution: 'fast' \(expected a number\)"),
        (dict(resolution="-1"), 3, r"resolution: -1 \(expected > 0\)"),
        (dict(origin="[0.0, 0.0]"), 4, r"origin: .* \(expected \[x, y, yaw\], three numbers\)"),
        (dict(origin="[0.0, 0.0, 0.0"), 4, "unterminated list"),
        (dict(negate="2"), 5, r"negate: 2 \(expected 0 or 1\)"),
        (dict(occupied_thresh="1.5"), 6, r"occupied_thresh: 1.5 \(expected a number in \[0.0, 1.0\]\)"),
        (dict(free_thresh="0.9"), 7, "free_thresh 0.9 > occupied_thresh 0.65"),
        (dict(mode="raw"), 8, r"mode: 'raw' \(expected trinary or scale\)"),
        (dict(image="gone.pgm"), 2, r"image file .*gone\.pgm' not found \(named by the 'image' key\)"),
        (dict(torchnav_start="[0, 0]"), None, "missing key torchnav_goal"),
        (dict(torchnav_start="[0, 0]", torchnav_goal="[5, 0]"), 9, r"torchnav_goal: \(row 5, col 0\) is off the 2 x 3 grid"),
        (dict(torchnav_start="[0, 1]", torchnav_goal="[1, 2]"), 8, r"torchnav_start: \(row 0, col 1\) is on an obstacle"),
        (dict(torchnav_start="[0, 0]", torchnav_goal="[0, 2]"), 9, r"goal \(row 0, col 2\) is unreachable"),
        (dict(torchnav_start="[0, 0]", torchnav_goal="0"), 9, r"torchnav_goal: 0 \(expected \[row, col\]"),
        (dict(torchnav_start_heading="5"), 8, r"torchnav_start_heading: 5 \(expected 0..3"),
    ],
)
def test_bad_ros_yaml(tmp_path, over, line, what):
    _pgm(tmp_path, b"P5\n3 2\n255\n" + bytes([254, 0, 254, 254, 0, 254]))  # column 1 is a wall
    y = _yaml(tmp_path, **over)
    with pytest.raises(MapFormatError, match=at(y, line) + what):
        read_ros(y)


def test_bad_yaml_syntax(tmp_path):
    _pgm(tmp_path, GOOD_P5)
    y = _yaml(tmp_path)
    y.write_text(y.read_text() + "just words\n")
    with pytest.raises(MapFormatError, match=at(y, 8) + "bad line 'just words' .*expected 'key: value'"):
        read_ros(y)
    y.write_text("image: m.pgm\n  nested: 1\n")
    with pytest.raises(MapFormatError, match=at(y, 2) + "indented line"):
        read_ros(y)
    y.write_text("image: m.pgm\nimage: n.pgm\n")
    with pytest.raises(MapFormatError, match=at(y, 2) + r"duplicate key 'image' \(first on line 1\)"):
        read_ros(y)


# --------------------------------------------------------------------------------------------------
# dispatch
# --------------------------------------------------------------------------------------------------


def test_load_rejects_unknown_suffixes_and_missing_files(tmp_path):
    for name, what in (("m.png", "unknown map suffix '.png'"), ("m.map.scen", "load the .map instead"),
                       ("m.pgm", "load the .yaml instead")):
        with pytest.raises(MapFormatError, match=at(tmp_path / name) + what):
            load(tmp_path / name)
    with pytest.raises(MapFormatError, match=at(tmp_path / "no.map") + "no such file"):
        load(tmp_path / "no.map")
    with pytest.raises(MapFormatError, match=at(tmp_path / "nowhere") + "no such file or folder"):
        load_many([tmp_path / "nowhere"])
    (tmp_path / "empty").mkdir()
    with pytest.raises(MapFormatError, match=at(tmp_path / "empty") + "folder holds no map file"):
        load_many(tmp_path / "empty")
