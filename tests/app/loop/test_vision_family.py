"""The vision on a family of swimmers across the range a lab prints (`tests.swimmers`), each
with the filters learned from five frames of it (`app.calibration.swimmer`), under the earlier
vision work's light and MJPG: found, placed on the exact silhouette's centroid, never a
swimmer in an empty frame; dust, a bubble and a smaller object beside it not taken for it; a
twin of it in the view is ambiguous, not a guess."""

import dataclasses

import cv2
import numpy as np
import pytest

from app.calibration.swimmer import learn
from app.loop.vision import VisionSettings, estimate
from drivers.base import Frame, Region
from simulators.twin.family import FAMILY
from tests.poses import UNEVEN
from tests.silhouette import exact_position_mm
from tests.swimmers import empty_shot, lighting, pose, shot, x_extent_mm

SETTINGS = VisionSettings(xy=Region(0, 0, 575, 284), xz=Region(0, 475, 575, 264))
FRAMES = 50
CLEAR_PX = 30  # the least room between a distractor and the swimmer, or another distractor


def learned_settings(member, rng) -> VisionSettings:
    video = [shot(member, *pose(member, rng), UNEVEN, k)[0] for k in range(5)]
    return dataclasses.replace(SETTINGS, pipeline=learn(video, SETTINGS).vision)


def errors_um(member, seed: int, draw=None) -> tuple[np.ndarray, list]:
    """Each found frame's error (µm, per axis) against the exact silhouette, and the frames not
    found (with what the estimate said)."""
    rng = np.random.default_rng(seed)
    settings = learned_settings(member, rng)
    errors, missed = [], []
    for k in range(FRAMES):
        posed = pose(member, rng)
        add = None if draw is None else (lambda image, p=posed: draw(image, member, p, rng))
        image, outline = shot(member, *posed, lighting(k % 8), 100 + k, add)
        found = estimate(Frame(k, 0.0, image), settings)
        if found.found:
            errors.append(np.subtract(found.position_mm, exact_position_mm(outline)) * 1e3)
        else:
            missed.append((k, found.flag, found.found_xy, found.found_xz))
    return np.array(errors), missed


@pytest.mark.parametrize("member", FAMILY, ids=lambda m: m.name)
def test_every_member_is_found_and_on_its_silhouettes_centroid(member):
    errors, missed = errors_um(member, seed=FAMILY.index(member))
    assert len(missed) <= 0.02 * FRAMES, missed
    assert np.all(np.sqrt(np.mean(np.square(errors), axis=0)) <= 20.0)
    assert np.all(np.abs(errors).max(axis=0) <= 60.0), np.abs(errors).max(axis=0)
    settings = learned_settings(member, np.random.default_rng(99))
    for k in range(8):  # the same lights, nobody in view
        assert not estimate(Frame(k, 0.0, empty_shot(member, lighting(k), k)), settings).found


def distractors(image, member, posed, rng) -> None:
    """A dust speck, a bubble and a dark rod of a third of the swimmer's length, in each view's
    channel, each at least CLEAR_PX from the swimmer, from each other and from the region's
    ends (where there is no such room, that one is left out)."""
    s = 0.0317
    low_mm, high_mm = x_extent_mm(member, *posed)
    rod_half_px = int(member.length_mm / s / 6)
    for top, height in ((0, 284), (475, 264)):
        taken = [(low_mm / s, high_mm / s)]  # columns spanned, the swimmer's first
        for kind in ("dust", "bubble", "rod"):
            half = {"dust": 4, "bubble": 22, "rod": rod_half_px}[kind]
            room = [
                c for c in range(half + CLEAR_PX, 575 - half - CLEAR_PX)
                if all(c + half + CLEAR_PX < a or c - half - CLEAR_PX > b for a, b in taken)
            ]  # fmt: skip
            if not room:
                continue
            column = int(rng.choice(room))
            taken.append((column - half, column + half))
            row = int(top + height // 2 + rng.uniform(-30, 30))
            if kind == "dust":
                cv2.circle(image, (column, row), int(rng.integers(2, 5)), 60, -1)
            elif kind == "bubble":
                radius = int(rng.integers(10, 22))
                cv2.circle(image, (column, row), radius, 245, -1)
                cv2.circle(image, (column, row), radius, 70, 2)
            else:
                cv2.line(image, (column - half, row), (column + half, row), 40, 6)


@pytest.mark.parametrize("member", FAMILY[:4] + FAMILY[5:8], ids=lambda m: m.name)
def test_dust_a_bubble_and_a_smaller_object_are_not_taken_for_the_swimmer(member):
    errors, missed = errors_um(member, seed=FAMILY.index(member), draw=distractors)
    # never a wrong position: a frame that could not tell says so and gives none
    assert all(flag is not None and flag.startswith("ambiguous") for _, flag, *_ in missed)
    assert len(missed) <= 0.02 * FRAMES, missed
    assert np.all(np.abs(errors).max(axis=0) <= 60.0), np.abs(errors).max(axis=0)


def test_a_second_swimmer_as_large_in_a_view_is_ambiguous_and_gives_no_position():
    member = FAMILY[5]
    rng = np.random.default_rng(3)
    settings = learned_settings(member, rng)
    posed = (np.array([5.0e-3, 0.0, 0.0]), np.array([1.0, 0.0, 0.0]), 0.4)
    image, _ = shot(member, *posed, UNEVEN, 1)
    low_mm, high_mm = x_extent_mm(member, *posed)
    left, right = int(low_mm / 0.0317) - 20, int(high_mm / 0.0317) + 20
    shift = right - left + 40
    image[60:230, left + shift : right + shift] = image[60:230, left:right]  # its twin beside it
    found = estimate(Frame(0, 0.0, image), settings)
    assert (found.found_xy, found.found_xz) == (True, True)
    assert found.flag == "ambiguous_xy"
    assert found.position_mm is None
