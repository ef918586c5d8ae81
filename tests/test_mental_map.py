import numpy as np
import pytest

from vexm_bt.vision.mental_map import (
    CLASSES,
    MIN_BRIGHTNESS,
    PALETTE,
    RELATION_COLOURS,
    UNSEGMENTED_BRIGHTNESS,
    Detection,
    Relation,
    brightness,
    class_index,
    render_mental_map,
)

# the reference image is 320x240 and the map 64x48: one map pixel is 5x5 reference pixels


def test_blank_map_is_black_and_shaped_h_w_3():
    img = render_mental_map([], size=(64, 48))
    assert img.shape == (48, 64, 3) and img.dtype == np.uint8
    assert not img.any()


def test_every_language_class_has_its_own_colour():
    assert set(PALETTE) == set(CLASSES) and len(CLASSES) == 16
    assert len(set(PALETTE.values())) == len(CLASSES)
    assert class_index("bottle") == 0 and class_index("hand") == 15


def test_box_filled_with_its_class_colour_only_inside():
    img = render_mental_map([Detection("cup", (50, 50, 100, 100))])
    assert tuple(img[15, 15]) == PALETTE["cup"]  # reference (75, 75)
    assert tuple(img[10, 10]) == PALETTE["cup"] and tuple(img[19, 19]) == PALETTE["cup"]  # rows/cols 10..19
    assert not img[20, 20].any() and not img[9, 9].any() and not img[5, 40].any()


def test_small_far_box_still_covers_one_pixel():
    img = render_mental_map([Detection("spanner", (101, 101, 102, 102))])
    assert tuple(img[20, 20]) == PALETTE["spanner"]
    assert (img.any(axis=2)).sum() == 1


def test_depth_scalar_nearer_is_brighter():
    near = render_mental_map([Detection("table", (0, 0, 50, 50), depth=0.8)])
    far = render_mental_map([Detection("table", (0, 0, 50, 50), depth=3.5)])
    assert tuple(near[2, 2]) == PALETTE["table"]  # the near end of the range: full colour
    expected = (np.array(PALETTE["table"]) * MIN_BRIGHTNESS).astype(np.uint8)
    assert tuple(far[2, 2]) == tuple(expected)


def test_depth_patch_modulates_pixels_and_unsegmented_pixels_are_dim():
    # a 2x2 patch over a 10x10-pixel map box: left column near, right column not the object's (0)
    patch = np.array([[0.8, 0.0], [0.8, 0.0]])
    img = render_mental_map([Detection("person", (0, 0, 50, 50), depth=patch)])
    colour = np.array(PALETTE["person"], dtype=float)
    assert tuple(img[3, 2]) == PALETTE["person"]
    assert tuple(img[3, 7]) == tuple((colour * UNSEGMENTED_BRIGHTNESS).astype(np.uint8))


def test_brightness_scale():
    # 0.8 m -> 1, 3.5 m -> MIN_BRIGHTNESS, halfway 2.15 m -> 1 - 0.7 / 2 = 0.65; beyond the range clamps
    assert brightness(0.8) == pytest.approx(1.0)
    assert brightness(2.15) == pytest.approx(1 - (1 - MIN_BRIGHTNESS) / 2)
    assert brightness(9.0) == pytest.approx(MIN_BRIGHTNESS)
    assert brightness(0.0) == pytest.approx(UNSEGMENTED_BRIGHTNESS)


def test_nearer_box_is_drawn_over_a_further_one():
    dets = [Detection("cup", (40, 40, 60, 60), depth=0.8), Detection("table", (0, 0, 320, 240), depth=3.0)]
    img = render_mental_map(dets)
    assert tuple(img[10, 10]) == PALETTE["cup"]


def test_relation_line_joins_box_centres_in_its_colour():
    dets = [Detection("cup", (0, 100, 10, 110)), Detection("table", (300, 100, 310, 110))]
    img = render_mental_map(dets, [Relation("on", 0, 1)])
    # centres (5, 105) and (305, 105) -> map (1, 21) and (61, 21): the row between is the line
    for x in range(3, 60):
        assert tuple(img[21, x]) == RELATION_COLOURS["on"]
    assert not img[25, 30].any()


def test_relation_as_tuple_and_out_of_range_indices_skipped():
    dets = [Detection("cup", (0, 0, 10, 10)), Detection("shelf", (300, 200, 310, 210))]
    a = render_mental_map(dets, [("inside", 0, 1)])
    b = render_mental_map(dets, [Relation("inside", 0, 1), ("on", 0, 5)])
    assert (a == b).all()
    assert (a == np.array(RELATION_COLOURS["inside"])).all(axis=2).sum() > 40


def test_other_sizes_and_reference():
    img = render_mental_map([Detection("door", (0, 0, 640, 480))], size=(32, 24), reference=(640, 480))
    assert img.shape == (24, 32, 3) and (img == np.array(PALETTE["door"])).all()


def test_floor_is_drawn_under_everything_even_when_nearer():
    dets = [Detection("floor", (0, 0, 320, 240), depth=0.9), Detection("toolbox", (100, 100, 150, 150), depth=3.5)]
    img = render_mental_map(dets)
    toolbox = (np.array(PALETTE["toolbox"]) * MIN_BRIGHTNESS).astype(np.uint8)
    assert tuple(img[25, 25]) == tuple(toolbox)
    assert img[2, 2].any()
