"""``--seeds`` lists: ranges and lists, and every bad value refused naming the problem."""

import pytest

from pursuit.config.run import MAX_SEEDS, parse_seeds
from pursuit.errors import ConfigError


def test_ranges_and_lists() -> None:
    assert parse_seeds("0-9") == list(range(10))
    assert parse_seeds("0,3,7") == [0, 3, 7]
    assert parse_seeds(" 4-6, 0 ") == [4, 5, 6, 0]
    assert parse_seeds("12") == [12]


@pytest.mark.parametrize(
    ("text", "says"),
    [
        ("", "names no seed"),
        ("-1", "never negative"),
        ("3,-2", "never negative"),
        ("0,0", "repeats seed(s) 0"),
        ("0-3,2", "repeats seed(s) 2"),
        ("5-1", "from low to high"),
        ("a", "not a seed or a range"),
        ("1,,2", "not a seed or a range"),
        (f"0-{MAX_SEEDS}", f"at most {MAX_SEEDS} seeds"),
        (str(2**63), "at most"),
    ],
)
def test_bad_seed_lists_name_the_problem(text: str, says: str) -> None:
    with pytest.raises(ConfigError, match="--seeds") as info:
        parse_seeds(text)
    assert says in str(info.value)
