"""Tests for hoseprint.process: bead areas, flow/speed, pump range, mortar mix design."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from hoseprint.process import (
    PAPER_MIX,
    Bead,
    MixDesign,
    Pump,
    flow_lpm,
    speed_mps,
)

# ---------------------------------------------------------------------------- bead


def test_rectangle_area_is_width_times_height() -> None:
    bead = Bead(width_m=0.04, height_m=0.015)
    assert bead.area_m2 == pytest.approx(0.04 * 0.015, rel=1e-15)


def test_stadium_area_is_rectangle_plus_two_half_discs() -> None:
    w, h = 0.05, 0.02
    bead = Bead(width_m=w, height_m=h, shape="stadium")
    core = (w - h) * h  # 0.03 * 0.02 = 6e-4
    ends = 2 * 0.5 * math.pi * (h / 2) ** 2  # two half discs of radius h/2
    assert bead.area_m2 == pytest.approx(core + ends, rel=1e-14)
    assert bead.area_m2 < Bead(w, h).area_m2  # the rounded ends remove the corners


def test_stadium_with_equal_sides_is_a_circle() -> None:
    d = 0.03
    bead = Bead(width_m=d, height_m=d, shape="stadium")
    assert bead.area_m2 == pytest.approx(math.pi * (d / 2) ** 2, rel=1e-14)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"width_m": -0.02, "height_m": 0.01}, r"width_m must be > 0, got -0\.02"),
        ({"width_m": 0.02, "height_m": 0.0}, r"height_m must be > 0, got 0\.0"),
        ({"width_m": float("nan"), "height_m": 0.01}, r"width_m must be finite, got nan"),
        ({"width_m": 0.02, "height_m": float("inf")}, r"height_m must be finite, got inf"),
        ({"width_m": 0.02, "height_m": 0.01, "shape": "oval"}, r"shape must be one of .*'oval'"),
        (
            {"width_m": 0.01, "height_m": 0.02, "shape": "stadium"},
            r"width_m must be >= height_m for a stadium bead \(its semicircular sides have "
            r"diameter height_m\), got width_m=0\.01 < height_m=0\.02",
        ),
        ({"width_m": "2 cm", "height_m": 0.01}, r"width_m must be a number, got '2 cm' \(str\)"),
        ({"width_m": 0.02, "height_m": True}, r"height_m must be a number, got True \(bool\)"),
        (
            {"width_m": 0.05, "height_m": 0.06},
            r"width_m must be >= height_m for a rectangle bead \(a bead taller than it is wide "
            r"cannot carry the layers above it\), got width_m=0\.05 < height_m=0\.06",
        ),
    ],
)
def test_bead_rejects_bad_input(kwargs: dict[str, object], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        Bead(**kwargs)  # type: ignore[arg-type]


# ---------------------------------------------------------------------------- flow


def test_flow_is_speed_times_area_in_litres_per_minute() -> None:
    bead = Bead(width_m=0.04, height_m=0.02)  # 8e-4 m^2
    # 0.05 m/s * 8e-4 m^2 = 4e-5 m^3/s = 4e-5 * 1000 L * 60 s/min = 2.4 L/min
    assert flow_lpm(0.05, bead) == pytest.approx(2.4, rel=1e-14)
    assert isinstance(flow_lpm(0.05, bead), float)


def test_speed_is_flow_over_area() -> None:
    bead = Bead(width_m=0.05, height_m=0.02, shape="stadium")
    area = (0.05 - 0.02) * 0.02 + math.pi * 0.02**2 / 4
    q = 6.0  # L/min = 6e-3 m^3 / 60 s = 1e-4 m^3/s
    assert speed_mps(q, bead) == pytest.approx(1e-4 / area, rel=1e-14)


def test_flow_and_speed_are_batched_and_keep_shape() -> None:
    bead = Bead(width_m=0.04, height_m=0.02)
    v = np.array([[0.0, 0.01, 0.02], [0.05, 0.1, 0.2]])
    q = flow_lpm(v, bead)
    assert isinstance(q, np.ndarray)
    assert q.shape == (2, 3)
    np.testing.assert_allclose(q, v * 0.04 * 0.02 * 60_000.0, rtol=1e-14)


@given(
    v=st.floats(min_value=0.0, max_value=2.0, allow_nan=False),
    w=st.floats(min_value=0.005, max_value=0.2),
    h_ratio=st.floats(min_value=0.05, max_value=1.0),
    shape=st.sampled_from(["rectangle", "stadium"]),
)
def test_flow_speed_round_trip(v: float, w: float, h_ratio: float, shape: str) -> None:
    bead = Bead(width_m=w, height_m=w * h_ratio, shape=shape)
    assert speed_mps(flow_lpm(v, bead), bead) == pytest.approx(v, rel=1e-12, abs=1e-300)


@pytest.mark.parametrize(("func", "name"), [(flow_lpm, "speed_mps"), (speed_mps, "flow_lpm")])
def test_flow_speed_reject_negative_and_nan(func, name: str) -> None:
    bead = Bead(width_m=0.04, height_m=0.02)
    with pytest.raises(ValueError, match=rf"{name}\[1\] must be >= 0, got -0\.5"):
        func(np.array([0.1, -0.5]), bead)
    with pytest.raises(ValueError, match=rf"{name} must be finite, got nan"):
        func(float("nan"), bead)
    with pytest.raises(ValueError, match=r"bead must be a Bead, got float"):
        func(0.1, 0.0008)


# ---------------------------------------------------------------------------- pump


def test_pump_defaults_are_the_papers_pump() -> None:
    pump = Pump()
    assert (pump.min_flow_lpm, pump.max_flow_lpm, pump.max_pressure_bar) == (2.0, 15.0, 15.0)
    assert pump.max_pressure_pa == pytest.approx(15.0 * 1e5)


def test_pump_accepts_flows_in_range_inclusive() -> None:
    pump = Pump()
    pump.check_flow(2.0)
    pump.check_flow(15.0)
    pump.check_flow(np.array([2.0, 7.5, 15.0]))
    np.testing.assert_array_equal(
        pump.within_range(np.array([1.99, 2.0, 15.0, 15.01])), [False, True, True, False]
    )


def test_pump_rejects_flow_above_range() -> None:
    with pytest.raises(ValueError, match=r"flow_lpm 17\.3 is outside the pump's range 2–15 L/min"):
        Pump().check_flow(17.3)


def test_pump_rejects_first_bad_flow_in_array() -> None:
    with pytest.raises(ValueError, match=r"flow_lpm 1\.5 is outside the pump's range 2–15 L/min"):
        Pump().check_flow(np.array([5.0, 1.5, 20.0]))


def test_pump_rejects_nan_flow() -> None:
    with pytest.raises(ValueError, match=r"flow_lpm\[1\] must be finite, got nan"):
        Pump().check_flow([3.0, float("nan")])
    with pytest.raises(ValueError, match=r"flow_lpm must be numbers, got 'fast'"):
        Pump().check_flow("fast")


def test_pump_range_for_a_bead_matches_hand_arithmetic() -> None:
    # a 40 x 20 mm bead at the pump's maximum 15 L/min:
    # 15 L/min = 0.015 m^3 / 60 s = 2.5e-4 m^3/s; / 8e-4 m^2 = 0.3125 m/s
    bead = Bead(width_m=0.04, height_m=0.02)
    assert speed_mps(Pump().max_flow_lpm, bead) == pytest.approx(0.3125, rel=1e-14)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"min_flow_lpm": -1.0}, r"min_flow_lpm must be >= 0, got -1\.0"),
        ({"max_flow_lpm": 1.0}, r"max_flow_lpm must be > min_flow_lpm \(2\.0\), got 1\.0"),
        ({"max_pressure_bar": 0.0}, r"max_pressure_bar must be > 0, got 0\.0"),
    ],
)
def test_pump_rejects_bad_parameters(kwargs: dict[str, float], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        Pump(**kwargs)


# ---------------------------------------------------------------------------- mix


def _absolute_volume_m3(mix: MixDesign, p) -> float:
    return (
        p.cement_kg / mix.cement_density_kg_m3
        + p.metakaolin_kg / mix.metakaolin_density_kg_m3
        + p.sand_kg / mix.sand_density_kg_m3
        + p.water_kg / mix.water_density_kg_m3
        + p.hrwr_kg / mix.hrwr_density_kg_m3
        + p.vma_kg / mix.vma_density_kg_m3
        + mix.air_content * p.volume_m3
    )


def test_paper_mix_closes_to_one_cubic_metre() -> None:
    p = PAPER_MIX.per_cubic_metre()
    assert p.volume_m3 == 1.0
    assert _absolute_volume_m3(PAPER_MIX, p) == pytest.approx(1.0, abs=1e-12)
    assert sum(p.volume_fractions.values()) == pytest.approx(1.0, abs=1e-12)


def test_paper_mix_binder_content_by_hand() -> None:
    # absolute volume per kg of binder, m^3/kg, written out:
    v = (
        0.8 / 3150  # cement
        + 0.2 / 2500  # metakaolin
        + 1.2 / 2650  # sand (SSD)
        + 0.38 / 1000  # water
        + 5e-6  # HRWR, 5 mL
        + 3e-6  # VMA, 3 mL
    )
    binder = (1 - 0.02) / v
    p = PAPER_MIX.per_cubic_metre()
    assert p.binder_kg == pytest.approx(binder, rel=1e-13)
    assert 700 < p.binder_kg < 1000  # a plausible binder-rich printing mortar


def test_paper_mix_reproduces_the_papers_ratios() -> None:
    p = PAPER_MIX.per_cubic_metre()
    b = p.cement_kg + p.metakaolin_kg
    assert p.cement_kg / b == pytest.approx(0.80, rel=1e-14)
    assert p.metakaolin_kg / b == pytest.approx(0.20, rel=1e-14)
    assert p.water_kg / b == pytest.approx(0.38, rel=1e-14)
    assert p.sand_kg / b == pytest.approx(1.2, rel=1e-14)
    assert p.hrwr_l * 1000 / b == pytest.approx(5.0, rel=1e-14)  # mL per kg binder
    assert p.vma_l * 1000 / b == pytest.approx(3.0, rel=1e-14)
    assert p.hrwr_kg == pytest.approx(p.hrwr_l / 1000 * 1070, rel=1e-14)
    assert p.vma_kg == pytest.approx(p.vma_l / 1000 * 1010, rel=1e-14)
    assert p.air_fraction == 0.02


def test_fresh_density_is_mass_over_volume() -> None:
    p = PAPER_MIX.per_cubic_metre()
    total = p.cement_kg + p.metakaolin_kg + p.sand_kg + p.water_kg + p.hrwr_kg + p.vma_kg
    assert p.fresh_density_kg_m3 == pytest.approx(total, rel=1e-14)
    assert 2000 < p.fresh_density_kg_m3 < 2400


@given(
    mk=st.floats(min_value=0.0, max_value=1.0),
    wb=st.floats(min_value=0.2, max_value=0.8),
    sb=st.floats(min_value=0.0, max_value=4.0),
    air=st.floats(min_value=0.0, max_value=0.2),
    hrwr=st.floats(min_value=0.0, max_value=20.0),
)
def test_any_mix_closes_to_one_cubic_metre(
    mk: float, wb: float, sb: float, air: float, hrwr: float
) -> None:
    mix = MixDesign(
        metakaolin_fraction_of_binder=mk,
        water_binder_ratio=wb,
        sand_binder_ratio=sb,
        air_content=air,
        hrwr_ml_per_kg_binder=hrwr,
    )
    assert _absolute_volume_m3(mix, mix.per_cubic_metre()) == pytest.approx(1.0, abs=1e-12)


def test_batch_scales_with_volume_and_waste() -> None:
    per_m3 = PAPER_MIX.per_cubic_metre()
    job = PAPER_MIX.batch(0.25, waste_fraction=0.1)
    factor = 0.25 * 1.1
    assert job.volume_m3 == pytest.approx(factor, rel=1e-15)
    for name in (
        "cement_kg",
        "metakaolin_kg",
        "sand_kg",
        "water_kg",
        "hrwr_l",
        "vma_l",
        "hrwr_kg",
        "vma_kg",
    ):
        assert getattr(job, name) == pytest.approx(getattr(per_m3, name) * factor, rel=1e-14)
    assert job.volume_fractions == per_m3.volume_fractions
    assert job.fresh_density_kg_m3 == pytest.approx(per_m3.fresh_density_kg_m3, rel=1e-14)
    assert _absolute_volume_m3(PAPER_MIX, job) == pytest.approx(factor, abs=1e-12)


def test_batch_default_waste_is_ten_percent() -> None:
    assert PAPER_MIX.batch(2.0).volume_m3 == pytest.approx(2.0 * 1.1, rel=1e-15)
    assert PAPER_MIX.batch(2.0, waste_fraction=0.0).volume_m3 == 2.0


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"water_binder_ratio": 0.0}, r"water_binder_ratio must be > 0, got 0\.0"),
        ({"water_binder_ratio": -0.38}, r"water_binder_ratio must be > 0, got -0\.38"),
        ({"air_content": 1.0}, r"air_content must be in \[0, 1\), got 1\.0"),
        ({"air_content": -0.01}, r"air_content must be in \[0, 1\), got -0\.01"),
        ({"sand_binder_ratio": float("nan")}, r"sand_binder_ratio must be finite, got nan"),
        ({"hrwr_ml_per_kg_binder": -5.0}, r"hrwr_ml_per_kg_binder must be >= 0, got -5\.0"),
        (
            {"metakaolin_fraction_of_binder": 1.2},
            r"metakaolin_fraction_of_binder must be in \[0, 1\], got 1\.2",
        ),
        ({"cement_density_kg_m3": 0.0}, r"cement_density_kg_m3 must be > 0, got 0\.0"),
        ({"vma_density_kg_m3": float("inf")}, r"vma_density_kg_m3 must be finite, got inf"),
    ],
)
def test_mix_rejects_bad_input(kwargs: dict[str, float], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        MixDesign(**kwargs)


@pytest.mark.parametrize(
    ("args", "match"),
    [
        ((-1.0,), r"volume_m3 must be > 0, got -1\.0"),
        ((float("nan"),), r"volume_m3 must be finite, got nan"),
        ((1.0, -0.1), r"waste_fraction must be >= 0, got -0\.1"),
    ],
)
def test_batch_rejects_bad_input(args: tuple[float, ...], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        PAPER_MIX.batch(*args)
