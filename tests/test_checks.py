"""torchrl_novelty/checks.py: the constructors' argument checks and their messages."""

import pytest

from torchrl_novelty.checks import check_layer_sizes, check_positive_int


@pytest.mark.parametrize("value", [0, -3, 1.0, True, "4", None])
def test_a_positive_int_refuses_anything_else_by_name(value):
    with pytest.raises(ValueError, match=f"n_features must be an integer >= 1; got {value!r}"):
        check_positive_int("n_features", value)


def test_layer_sizes_take_any_sequence_and_return_a_tuple():
    assert check_layer_sizes("hidden", [8, 4]) == (8, 4) and check_layer_sizes("hidden", (), allow_empty=True) == ()


@pytest.mark.parametrize("value, message", [
    (64, "hidden must be a non-empty sequence of layer widths, e.g. (64, 64); got 64"),
    ("64", "hidden must be a non-empty sequence of layer widths, e.g. (64, 64); got '64'"),
    ((), "hidden must be a non-empty sequence of layer widths, e.g. (64, 64); got ()"),
    ((8, 0), "every width in hidden must be an integer >= 1; got 0"),
])
def test_bad_layer_sizes_are_named(value, message):
    with pytest.raises(ValueError) as error:
        check_layer_sizes("hidden", value)
    assert str(error.value) == message
