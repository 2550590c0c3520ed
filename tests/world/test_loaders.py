"""Map loaders: built-in environments, MovingAI text, ROS map_server YAML + image, plain images."""

from __future__ import annotations

import hashlib
from importlib import resources
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from searchtrack.errors import MapError, UnknownNameError
from searchtrack.world import (
    BUILTIN_ENVS,
    load_env,
    load_image,
    load_map,
    load_movingai,
    load_ros_yaml,
)

SHARED_MAPS = Path("/work/shared/data/maps")

#: (env, file, obstacle cells '@', free cells '.', git blob id), from shared/data/PROVENANCE.md.
CITY_MAPS = [
    ("city1", "Boston_0_256.map", 17768, 47768, "66a415e228f49aa4a94a95d02ccbe83962106f83"),
    ("city2", "Shanghai_0_256.map", 16829, 48707, "3494aa00b6e3d63c4c7ff09c68f5fa21313872d0"),
    ("berlin1", "Berlin_1_256.map", 17996, 47540, "542dd07e3d5082bb0a6da58dc82cbf58efd3f673"),
]


def write_map(path: Path, text: str) -> Path:
    """Write ``text`` byte for byte (no newline translation)."""
    path.write_bytes(text.encode("ascii"))
    return path


def movingai(rows: list[str], height: int | None = None, width: int | None = None) -> str:
    h = len(rows) if height is None else height
    w = len(rows[0]) if width is None else width
    return f"type octile\nheight {h}\nwidth {w}\nmap\n" + "".join(r + "\n" for r in rows)


def git_blob_id(data: bytes) -> str:
    return hashlib.sha1(b"blob %d\0" % len(data) + data).hexdigest()


# ---------------------------------------------------------------------- built-in environments
@pytest.mark.parametrize(("env", "file", "obstacles", "free", "blob"), CITY_MAPS)
def test_builtin_city_map_shape_resolution_and_obstacles(env, file, obstacles, free, blob):
    m = load_env(env)
    assert m.shape == (256, 256)
    assert m.resolution_m == 0.4
    assert m.origin_m == (0.0, 0.0)
    assert m.size_m == pytest.approx((102.4, 102.4))
    assert int(m.occupied.sum()) == obstacles
    assert int((~m.occupied).sum()) == free
    assert m.name == env


@pytest.mark.parametrize(("env", "file", "obstacles", "free", "blob"), CITY_MAPS)
def test_shipped_map_files_are_the_provenance_files(env, file, obstacles, free, blob):
    assert BUILTIN_ENVS[env].file == file
    shipped = (resources.files("searchtrack") / "data" / "maps" / file).read_bytes()
    assert git_blob_id(shipped) == blob
    assert shipped == (SHARED_MAPS / file).read_bytes()


def test_builtin_open_is_an_empty_50m_square():
    m = load_env("open")
    assert m.resolution_m == 0.4
    assert m.size_m == pytest.approx((50.0, 50.0))
    assert m.shape == (125, 125)
    assert not m.occupied.any()


def test_builtin_berlin_large_is_1024_square():
    m = load_env("berlin-large")
    assert m.shape == (1024, 1024)
    assert m.resolution_m == 0.4
    assert int(m.occupied.sum()) == 253828
    assert int((~m.occupied).sum()) == 794748


def test_load_env_is_cached_and_rejects_unknown_names():
    assert load_env("city1") is load_env("city1")
    with pytest.raises(UnknownNameError, match="nowhere"):
        load_env("nowhere")


def test_builtin_maps_are_not_flipped_or_mirrored_relative_to_the_file():
    # Read the text file by hand: text row 0 is the top of the map (highest row index).
    text = (SHARED_MAPS / "Boston_0_256.map").read_text().splitlines()[4:]
    expected = np.array([[c != "." for c in row] for row in text])[::-1]
    np.testing.assert_array_equal(load_env("city1").occupied, expected)


# ---------------------------------------------------------------------- MovingAI text quirks
def test_crlf_shanghai_parses():
    raw = (SHARED_MAPS / "Shanghai_0_256.map").read_bytes()
    assert b"\r\n" in raw  # the quirk under test is really there
    m = load_movingai(SHARED_MAPS / "Shanghai_0_256.map", 0.4)
    assert m.shape == (256, 256)
    assert int(m.occupied.sum()) == 16829


def test_no_final_newline_berlin_parses():
    raw = (SHARED_MAPS / "Berlin_1_256.map").read_bytes()
    assert not raw.endswith(b"\n")
    m = load_map(SHARED_MAPS / "Berlin_1_256.map")
    assert m.shape == (256, 256)
    assert m.resolution_m == 0.4
    assert int(m.occupied.sum()) == 17996


def test_empty_32_map_loads_with_given_resolution():
    m = load_map(SHARED_MAPS / "empty-32-32.map", 1.0)
    assert m.shape == (32, 32)
    assert m.resolution_m == 1.0
    assert m.size_m == (32.0, 32.0)
    assert not m.occupied.any()
    assert m.name == "empty-32-32"


@pytest.mark.parametrize("newline", ["\n", "\r\n"])
@pytest.mark.parametrize("final_newline", [True, False])
def test_small_map_line_end_variants_parse_alike(tmp_path, newline, final_newline):
    lines = ["type octile", "height 2", "width 3", "map", "@..", "..T"]
    text = newline.join(lines) + (newline if final_newline else "")
    m = load_movingai(write_map(tmp_path / "v.map", text), 0.5)
    np.testing.assert_array_equal(m.occupied, [[False, False, True], [True, False, False]])


def test_first_text_row_is_the_top_row(tmp_path):
    path = write_map(tmp_path / "o.map", movingai(["@...", "....", "...T"]))
    m = load_movingai(path, 0.5)
    assert m.shape == (3, 4)
    # '@' is the first character of the first text row: top-left, i.e. highest y, smallest x.
    assert m.occupied[2, 0]
    assert m.occupied[0, 3]  # 'T': last row of the text, bottom-right
    assert int(m.occupied.sum()) == 2
    assert m.is_free(np.array([[0.25, 1.25], [1.75, 0.25]])).tolist() == [False, False]
    assert m.is_free(np.array([[0.25, 0.25], [1.75, 1.25]])).tolist() == [True, True]
    # The '@' cell's centre is the highest cell centre of the map.
    np.testing.assert_allclose(m.to_world(np.array([2, 0])), [0.25, m.size_m[1] - 0.25])


def test_obstacle_and_passable_characters(tmp_path):
    path = write_map(tmp_path / "c.map", movingai(["T@OW.GS", "......."]))
    m = load_movingai(path, 1.0)
    # The text's first row is the top row (index 1).
    assert m.occupied[1].tolist() == [True, True, True, True, False, False, False]
    assert not m.occupied[0].any()


@pytest.mark.parametrize("char", list("T@OW"))
def test_each_obstacle_character_blocks(tmp_path, char):
    m = load_movingai(write_map(tmp_path / "x.map", movingai([f".{char}", ".."])), 1.0)
    assert m.occupied.tolist() == [[False, False], [False, True]]


@pytest.mark.parametrize("char", list(".GS"))
def test_each_passable_character_is_free(tmp_path, char):
    m = load_movingai(write_map(tmp_path / "x.map", movingai([f"@{char}", "@@"])), 1.0)
    assert m.occupied.tolist() == [[True, True], [True, False]]


def test_resolution_and_name_are_used(tmp_path):
    m = load_movingai(write_map(tmp_path / "street.map", movingai(["...", "..."])), 0.25)
    assert m.resolution_m == 0.25
    assert m.size_m == (0.75, 0.5)
    assert m.name == "street"
    assert str(tmp_path / "street.map") in m.source


# ---------------------------------------------------------------------- broken MovingAI files
HEADER = "type octile\nheight 3\nwidth 3\nmap\n"

BROKEN = {
    # name: (text, line the message must name, a word the message must contain)
    "bad header line": ("type octile\nheigth 3\nwidth 3\nmap\n...\n...\n...\n", 2, "heigth"),
    "missing map line": ("type octile\nheight 3\nwidth 3\n...\n...\n...\n", 4, "map"),
    "row too long": (HEADER + "...\n....\n...\n", 6, "4"),
    "row too short": (HEADER + "...\n...\n..\n", 7, "2"),
    "unknown character": (HEADER + "...\n.x.\n...\n", 6, "x"),
    "too few rows": (HEADER + "...\n...\n", 7, "rows"),
    "extra trailing text": (HEADER + "...\n...\n...\nhello\n", 8, "extra"),
    "extra trailing row": (HEADER + "...\n...\n...\n...\n", 8, "extra"),
}


@pytest.mark.parametrize("case", list(BROKEN))
def test_broken_movingai_names_file_and_line(tmp_path, case):
    text, line, word = BROKEN[case]
    path = write_map(tmp_path / "broken.map", text)
    with pytest.raises(MapError) as exc:
        load_movingai(path, 0.4)
    msg = str(exc.value)
    assert f"{path}:{line}:" in msg
    assert word in msg
    assert "\n" not in msg


def test_header_only_file_is_missing_the_map_line(tmp_path):
    path = write_map(tmp_path / "h.map", "type octile\nheight 3\nwidth 3\n")
    with pytest.raises(MapError, match="'map'") as exc:
        load_movingai(path, 0.4)
    assert str(path) in str(exc.value)


@pytest.mark.parametrize(
    "text",
    [
        "",
        "type octile\nwidth 3\nmap\n...\n...\n...\n",  # no height
        "type octile\nheight 1\nwidth 3\nmap\n...\n",  # below the 2x2 minimum
    ],
)
def test_other_broken_headers_raise_map_error(tmp_path, text):
    path = write_map(tmp_path / "e.map", text)
    with pytest.raises(MapError) as exc:
        load_movingai(path, 0.4)
    assert str(path) in str(exc.value)


def test_non_integer_height_is_a_map_error_naming_the_file(tmp_path):
    path = write_map(tmp_path / "n.map", "type octile\nheight three\nwidth 3\nmap\n...\n...\n...\n")
    with pytest.raises(MapError, match="integer") as exc:
        load_movingai(path, 0.4)
    assert str(path) in str(exc.value)


def test_non_integer_height_names_the_line(tmp_path):
    path = write_map(tmp_path / "n.map", "type octile\nheight three\nwidth 3\nmap\n...\n...\n...\n")
    with pytest.raises(MapError) as exc:
        load_movingai(path, 0.4)
    assert f"{path}:2:" in str(exc.value)


def test_extra_text_after_blank_lines_names_its_own_line(tmp_path):
    path = write_map(tmp_path / "t.map", HEADER + "...\n...\n...\n\n\nhello\n")
    with pytest.raises(MapError) as exc:
        load_movingai(path, 0.4)
    assert f"{path}:10:" in str(exc.value)


def test_trailing_blank_lines_are_accepted(tmp_path):
    m = load_movingai(write_map(tmp_path / "b.map", HEADER + "...\n...\n...\n\n\n"), 0.4)
    assert m.shape == (3, 3)


def test_binary_file_is_a_map_error(tmp_path):
    path = tmp_path / "bin.map"
    path.write_bytes(b"type octile\nheight 2\nwidth 2\nmap\n.\xff\n..\n")
    with pytest.raises(MapError) as exc:
        load_movingai(path, 0.4)
    assert f"{path}:5:" in str(exc.value)


# ---------------------------------------------------------------------- ROS map_server + images
# Image rows top to bottom; 0 black (occupied), 255 white (free).
PIXELS = np.array(
    [
        [0, 255, 255, 255, 255, 255],
        [255, 255, 128, 255, 50, 255],
        [255, 255, 255, 100, 255, 255],
        [255, 255, 255, 255, 255, 0],
    ],
    dtype=np.uint8,
)


def write_ros(tmp_path: Path, ext: str, **meta) -> Path:
    image = tmp_path / f"room.{ext}"
    Image.fromarray(PIXELS).save(image)
    fields = {
        "image": image.name,
        "resolution": 0.05,
        "origin": "[-1.5, 2.0, 0.0]",
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
    }
    fields.update(meta)
    text = "".join(f"{k}: {v}\n" for k, v in fields.items() if v is not None)
    yaml = tmp_path / "room.yaml"
    yaml.write_text(text)
    return yaml


@pytest.mark.parametrize("ext", ["pgm", "png"])
def test_ros_yaml_frame_threshold_and_flip(tmp_path, ext):
    m = load_ros_yaml(write_ros(tmp_path, ext))
    assert m.shape == (4, 6)
    assert m.resolution_m == 0.05
    assert m.origin_m == (-1.5, 2.0)
    # Occupancy 1 - grey > 0.65: black (1.0) and 50 (0.80) are obstacles; 100 (0.61) and
    # 128 (0.50) are not. The image's top row becomes the highest grid row.
    expected = np.flipud(PIXELS < 255 * 0.35)
    np.testing.assert_array_equal(m.occupied, expected)
    assert m.occupied[3, 0] and m.occupied[0, 5] and m.occupied[2, 4]
    assert int(m.occupied.sum()) == 3
    # The top-left pixel's centre in world coordinates: origin + (0.5, H - 0.5) * resolution.
    np.testing.assert_allclose(m.to_world(np.array([3, 0])), [-1.5 + 0.025, 2.0 + 0.175])
    assert not m.is_free(np.array([-1.5 + 0.01, 2.0 + 0.19]))
    assert m.is_free(np.array([-1.5 + 0.01, 2.0 + 0.01]))


def test_ros_yaml_negate_and_threshold(tmp_path):
    m = load_ros_yaml(write_ros(tmp_path, "pgm", negate=1))
    np.testing.assert_array_equal(m.occupied, np.flipud(PIXELS > 255 * 0.65))
    m = load_ros_yaml(write_ros(tmp_path, "pgm", occupied_thresh=0.3))
    np.testing.assert_array_equal(m.occupied, np.flipud(PIXELS < 255 * 0.7))
    assert int(m.occupied.sum()) == 5


def test_ros_yaml_via_load_map_uses_its_own_resolution(tmp_path):
    m = load_map(write_ros(tmp_path, "png"), 0.7)
    assert m.resolution_m == 0.05


def test_ros_yaml_without_origin_defaults_to_zero(tmp_path):
    m = load_ros_yaml(write_ros(tmp_path, "pgm", origin=None))
    assert m.origin_m == (0.0, 0.0)


def test_ros_yaml_missing_image_key(tmp_path):
    yaml = write_ros(tmp_path, "pgm", image=None)
    with pytest.raises(MapError, match="image") as exc:
        load_ros_yaml(yaml)
    assert str(yaml) in str(exc.value)


@pytest.mark.parametrize("value", ["abc", "0", "-0.05"])
def test_ros_yaml_bad_resolution_names_file_and_line(tmp_path, value):
    yaml = write_ros(tmp_path, "pgm", resolution=value)
    with pytest.raises(MapError, match="resolution") as exc:
        load_ros_yaml(yaml)
    assert f"{yaml}:2:" in str(exc.value)


def test_ros_yaml_rotated_origin_is_rejected(tmp_path):
    yaml = write_ros(tmp_path, "pgm", origin="[0.0, 0.0, 0.5]")
    with pytest.raises(MapError, match="yaw") as exc:
        load_ros_yaml(yaml)
    assert f"{yaml}:3:" in str(exc.value)


def test_ros_yaml_image_file_missing(tmp_path):
    yaml = write_ros(tmp_path, "pgm", image="gone.pgm")
    with pytest.raises(MapError, match=r"gone\.pgm"):
        load_ros_yaml(yaml)


def test_plain_png_via_load_map(tmp_path):
    path = tmp_path / "plain.png"
    Image.fromarray(PIXELS).save(path)
    m = load_map(path, 0.25)
    assert m.resolution_m == 0.25
    assert m.origin_m == (0.0, 0.0)
    assert m.size_m == (1.5, 1.0)
    np.testing.assert_array_equal(m.occupied, np.flipud(PIXELS < 255 * 0.35))
    assert m.name == "plain"


def test_plain_rgb_png_via_load_image(tmp_path):
    path = tmp_path / "rgb.png"
    Image.fromarray(np.stack([PIXELS] * 3, axis=-1)).save(path)
    m = load_image(path, 0.1)
    np.testing.assert_array_equal(m.occupied, np.flipud(PIXELS < 255 * 0.35))


def _cut_png(path):
    Image.fromarray(PIXELS).save(path)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


@pytest.mark.parametrize(
    "name, damage",
    [
        ("broken.png", lambda path: path.write_text("this is not a PNG")),
        # Header readable, pixel data short: Pillow fails while decoding, not while opening.
        ("short.pgm", lambda path: path.write_bytes(b"P2\n3 3\n255\n0 0 0\n")),
        ("short.png", _cut_png),
    ],
)
def test_corrupt_image_is_a_map_error(tmp_path, name, damage):
    path = tmp_path / name
    damage(path)
    with pytest.raises(MapError, match="not a readable image") as exc:
        load_map(path, 0.1)
    assert str(path) in str(exc.value)


def test_unknown_extension(tmp_path):
    path = tmp_path / "map.txt"
    path.write_text("hello")
    with pytest.raises(MapError, match=r"\.txt") as exc:
        load_map(path)
    assert str(path) in str(exc.value)


@pytest.mark.parametrize("name", ["missing.map", "missing.yaml", "missing.png"])
def test_nonexistent_file(tmp_path, name):
    path = tmp_path / name
    with pytest.raises(MapError) as exc:
        load_map(path)
    assert str(path) in str(exc.value)


def test_load_map_rejects_non_positive_resolution(tmp_path):
    path = write_map(tmp_path / "r.map", movingai(["...", "..."]))
    with pytest.raises(MapError, match="resolution"):
        load_map(path, 0.0)
    with pytest.raises(MapError, match="resolution"):
        load_map(path, -0.4)
