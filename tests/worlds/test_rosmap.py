"""ROS map_server reading: the shipped maps, the pixel rules on tiny hand-made images, errors.

Tiny images are written as the map is seen: the first line is the image's top
row, which becomes the grid's highest row (row 0 is at the bottom).
"""

from __future__ import annotations

import io

import numpy as np
import pytest
from PIL import Image

from server.explore.geometry import FREE, OCCUPIED, UNKNOWN
from server.worlds.errors import WorldError
from server.worlds.rosmap import MapError, load_map, map_from_bytes, write_map
from server.worlds.shipped import MAPS_DIR
from server.worlds.starts import label_regions

MAPS = MAPS_DIR

# name: (rows, cols, resolution, free area of the largest 4-connected region, m2),
# the sizes and areas of server/worlds/maps/NOTICE.md.
SHIPPED = {
    "lse_arena": (60, 80, 0.05, 11),
    "small_house": (500, 500, 0.05, 156),
    "depot": (307, 604, 0.04, 272),
    "willow": (945, 1165, 0.05, 1364),
}


def pgm(rows: list[list[int]]) -> bytes:
    """A binary PGM (P5, maxval 255) from grey levels, first list = top row."""
    a = np.asarray(rows, dtype=np.uint8)
    return f"P5\n{a.shape[1]} {a.shape[0]}\n255\n".encode() + a.tobytes()


def write_pair(tmp_path, image: bytes, extra: str = "", name: str = "m", suffix: str = ".pgm"):
    (tmp_path / f"{name}{suffix}").write_bytes(image)
    yaml_path = tmp_path / f"{name}.yaml"
    yaml_path.write_text(
        f"image: {name}{suffix}\nresolution: 0.1\norigin: [1.0, -2.0, 0.0]\n" + extra
    )
    return yaml_path


@pytest.mark.parametrize("name", sorted(SHIPPED))
def test_shipped_maps_load_with_their_sizes_and_free_areas(name):
    rows, cols, res, area = SHIPPED[name]
    m = load_map(f"{MAPS}/{name}.yaml")
    assert (m.geometry.rows, m.geometry.cols) == (rows, cols)
    assert m.geometry.resolution_m == res
    labels, _ = label_regions(m.free)
    largest = np.bincount(labels[labels >= 0]).max() * res * res
    assert largest == pytest.approx(area, abs=1.0)


def test_rows_flip_and_trinary_thresholds(tmp_path):
    # grey 0 -> p = 1 occupied; 254 -> p ~ 0.004 free; 205 -> p ~ 0.196 unknown.
    m = load_map(write_pair(tmp_path, pgm([[0, 254, 205], [254, 254, 0]])))
    assert m.geometry.shape == (2, 3)
    assert (m.geometry.origin_x_m, m.geometry.origin_y_m, m.geometry.resolution_m) == (
        1.0,
        -2.0,
        0.1,
    )
    # Image row 0 (top) is grid row 1.
    assert m.occupancy.tolist() == [[0, 0, 100], [100, 0, -1]]
    assert m.states.tolist() == [[FREE, FREE, OCCUPIED], [OCCUPIED, FREE, UNKNOWN]]
    assert m.obstacles.tolist() == [[False, False, True], [True, False, True]]


def test_negate_swaps_black_and_white(tmp_path):
    m = load_map(write_pair(tmp_path, pgm([[0, 254, 128]]), "negate: 1\n"))
    assert m.occupancy.tolist() == [[0, 100, -1]]


def test_custom_thresholds(tmp_path):
    # grey 51: p = 0.8, occupied by default, between 0.1 and 0.9 here; grey 230: p = 0.098.
    image = pgm([[51, 230, 0]])
    assert load_map(write_pair(tmp_path, image)).occupancy.tolist() == [[100, 0, 100]]
    custom = "occupied_thresh: 0.9\nfree_thresh: 0.1\n"
    m = load_map(write_pair(tmp_path, image, custom))
    assert m.occupancy.tolist() == [[-1, 0, 100]]


def test_scale_mode_keeps_grey_levels_as_unknown_space(tmp_path):
    # p = (255 - g) / 255 between free 0.196 and occupied 0.65 keeps 1 + floor(98 ratio).
    greys = [200, 128, 100]
    m = load_map(write_pair(tmp_path, pgm([greys]), "mode: scale\n"))
    p = (255 - np.array(greys)) / 255
    expected = 1 + np.floor(98 * (p - 0.196) / (0.65 - 0.196))
    assert m.occupancy[0].tolist() == expected.astype(int).tolist()
    assert (m.states == UNKNOWN).all()


def test_scale_mode_transparent_pixels_are_unknown(tmp_path):
    rgba = np.zeros((1, 2, 4), dtype=np.uint8)
    rgba[0, :, :3] = 254
    rgba[0, 0, 3] = 255
    rgba[0, 1, 3] = 0
    buf = io.BytesIO()
    Image.fromarray(rgba).save(buf, format="PNG")
    m = load_map(write_pair(tmp_path, buf.getvalue(), "mode: scale\n", suffix=".png"))
    assert m.occupancy.tolist() == [[0, -1]]


def test_raw_mode_reads_the_value_and_thresholds_it(tmp_path):
    m = load_map(write_pair(tmp_path, pgm([[0, 10, 50, 90, 100, 101, 255]]), "mode: raw\n"))
    assert m.occupancy.tolist() == [[0, 10, 50, 90, 100, -1, -1]]
    assert m.states.tolist() == [[FREE, FREE, UNKNOWN, OCCUPIED, OCCUPIED, UNKNOWN, UNKNOWN]]


def test_rgb_images_average_their_channels(tmp_path):
    rgb = np.array([[[0, 0, 0], [254, 254, 254], [255, 255, 0]]], dtype=np.uint8)
    buf = io.BytesIO()
    Image.fromarray(rgb).save(buf, format="PNG")
    m = load_map(write_pair(tmp_path, buf.getvalue(), suffix=".png"))
    assert m.occupancy.tolist() == [[100, 0, -1]]  # mean 170: p = 0.33, unknown


def test_write_map_round_trip(tmp_path):
    states = np.array([[FREE, OCCUPIED], [UNKNOWN, FREE]], dtype=np.int8)
    src = load_map(write_pair(tmp_path, pgm([[0, 254], [0, 0]])))
    out = tmp_path / "out.yaml"
    write_map(out, states, src.geometry)
    back = load_map(out)
    assert back.states.tolist() == states.tolist()
    assert back.geometry == src.geometry


BAD_YAML = {
    "not valid YAML": "image: [unclosed\n",
    "expected a mapping": "- just\n- a list\n",
    "missing required field 'resolution'": "image: m.pgm\norigin: [0, 0, 0]\n",
    "missing required field 'image'": "resolution: 0.05\norigin: [0, 0, 0]\n",
    "'resolution' must be a positive": "image: m.pgm\nresolution: -1\norigin: [0, 0, 0]\n",
    "field 'resolution' has a bad value": "image: m.pgm\nresolution: fine\norigin: [0, 0, 0]\n",
    "'resolution' 1e-06 m per pixel is outside 0.001-1": (
        "image: m.pgm\nresolution: 0.000001\norigin: [0, 0, 0]\n"
    ),
    "'resolution' 1e+300 m per pixel is outside": (
        "image: m.pgm\nresolution: 1e300\norigin: [0, 0, 0]\n"
    ),
    "'origin' must be three": "image: m.pgm\nresolution: 0.05\norigin: [0, 0]\n",
    "free_thresh < occupied_thresh": (
        "image: m.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n"
        "occupied_thresh: 0.2\nfree_thresh: 0.5\n"
    ),
    "unknown mode 'fancy'": "image: m.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nmode: fancy\n",
}


@pytest.mark.parametrize("problem", sorted(BAD_YAML))
def test_bad_yaml_names_the_problem(tmp_path, problem):
    (tmp_path / "m.pgm").write_bytes(pgm([[0]]))
    path = tmp_path / "bad.yaml"
    path.write_text(BAD_YAML[problem])
    with pytest.raises(MapError, match=r"bad\.yaml") as info:
        load_map(path)
    assert problem in str(info.value)
    assert "\n" not in str(info.value) and "<unicode string>" not in str(info.value)


def test_a_yaml_that_is_not_utf8_text_names_the_byte(tmp_path):
    """A Latin-1 comment, or the image given in the YAML's place."""
    (tmp_path / "m.pgm").write_bytes(pgm([[254]]))
    latin1 = tmp_path / "latin1.yaml"
    latin1.write_bytes(b"# caf\xe9\nimage: m.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n")
    with pytest.raises(MapError, match=r"latin1\.yaml: not UTF-8 text \(byte 0xe9 at 5\)"):
        load_map(latin1)
    with pytest.raises(MapError, match=r"m\.pgm: not UTF-8 text .*not its image"):
        load_map(tmp_path / "m.pgm")


def test_missing_yaml_and_missing_image(tmp_path):
    with pytest.raises(MapError, match="not found"):
        load_map(tmp_path / "nothing.yaml")
    path = tmp_path / "m.yaml"
    path.write_text("image: gone.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n")
    with pytest.raises(MapError, match=r"image 'gone.pgm' not found"):
        load_map(path)


def test_undecodable_image(tmp_path):
    """Text in the image's place, and a PGM cut short: each named in one line without
    the decoder's internals (an object's address)."""
    path = write_pair(tmp_path, b"this is not an image")
    with pytest.raises(MapError, match=r"m\.pgm: not a PGM or PNG image \(its first bytes") as text:
        load_map(path)
    path = write_pair(tmp_path, b"P5\n10 10\n255\n" + b"x" * 20)
    with pytest.raises(MapError, match=r"not a readable PGM/PNG image .*truncated") as short:
        load_map(path)
    for info in (text, short):
        assert " at 0x" not in str(info.value) and "BytesIO" not in str(info.value)


def test_sixteen_bit_image_is_refused(tmp_path):
    buf = io.BytesIO()
    Image.fromarray(np.array([[0, 65535]], dtype=np.uint16)).save(buf, format="PNG")
    with pytest.raises(MapError, match="16-bit"):
        map_from_bytes("m", "image: m.png\nresolution: 0.05\norigin: [0, 0, 0]\n", buf.getvalue())


def test_map_error_is_a_world_error():
    assert issubclass(MapError, WorldError)
