"""The many-seeds chamber benchmark (benchmarks/track_chamber_seeds.py): seed lists and the bars."""

import pytest


def test_seed_lists_and_bad_ones(load_benchmark):
    mod = load_benchmark("track_chamber_seeds")
    assert mod.parse_seeds("101-104,7") == [101, 102, 103, 104, 7]
    assert mod.parse_seeds("53") == [53]
    for bad in ("104-101", "a-b", "1,,2", "7.5"):
        with pytest.raises(SystemExit, match="--seeds"):
            mod.parse_seeds(bad)


def test_a_row_meets_a_bar_only_on_its_side(load_benchmark):
    mod = load_benchmark("track_chamber_seeds")
    row = {"recall": 0.97, "precision": 0.9799, "rms_px": 0.3, "id_switches_per_100": 0.49}
    assert mod.meets(row) == {"recall": True, "precision": False, "rms_px": False, "id_switches_per_100": True}
