"""Views: named splits, custom index lists, and the three input maps."""

import numpy as np
import pytest

from copier_run.errors import ConfigError
from copier_run.control.views import MaskInput, UnionInput, View, ViewInput, make_views, split_indices

NONE = {"a": None, "b": None, "c": None, "d": None}


def custom(**kw):
    return {**NONE, **kw}


# --------------------------------------------------------------------------- named splits
@pytest.mark.parametrize(
    "n, expected",
    [
        (6, [[1, 2, 3, 4, 5], [0, 2, 3, 4, 5]]),
        (11, [[1, 2, 3, 4, 5, 6, 7, 8, 9, 10], [0, 2, 3, 4, 5, 6, 7, 8, 9, 10]]),
    ],
)
def test_first_second_a_drops_0_b_drops_1(n, expected):
    assert split_indices("first_second", n) == expected


@pytest.mark.parametrize(
    "n, expected",
    [
        (6, [[1, 3, 5], [0, 2, 4]]),
        (11, [[1, 3, 5, 7, 9], [0, 2, 4, 6, 8, 10]]),
    ],
)
def test_odd_even_a_keeps_odd_b_keeps_even(n, expected):
    assert split_indices("odd_even", n) == expected


@pytest.mark.parametrize("n", [6, 11])
def test_full_split_is_two_copies_of_every_index(n):
    a, b = split_indices("full", n)
    assert a == list(range(n)) and b == list(range(n))
    assert a is not b  # two independent lists


@pytest.mark.parametrize(
    "n, expected",
    [
        (6, [[1, 2, 4, 5], [0, 2, 3, 5], [0, 1, 3, 4]]),
        (11, [[1, 2, 4, 5, 7, 8, 10], [0, 2, 3, 5, 6, 8, 9], [0, 1, 3, 4, 6, 7, 9, 10]]),
    ],
)
def test_thirds_view_j_drops_indices_congruent_to_j(n, expected):
    views = split_indices("thirds", n)
    assert views == expected
    for j, kept in enumerate(views):
        assert all(i % 3 != j for i in kept)
        assert sorted(set(range(n)) - set(kept)) == [i for i in range(n) if i % 3 == j]


def test_unknown_split_raises_config_error():
    with pytest.raises(ConfigError) as exc:
        split_indices("halves", 6)
    assert exc.value.key == "views.split"


@pytest.mark.parametrize("split, k", [("first_second", 2), ("odd_even", 2), ("full", 2), ("thirds", 3)])
def test_make_views_named_split(split, k):
    name, views = make_views(split, dict(NONE), 6)
    assert name == split
    assert [v.name for v in views] == list("ABC"[:k])
    assert [list(v.indices) for v in views] == split_indices(split, 6)
    assert all(v.full_dim == 6 for v in views)


def test_make_views_named_split_too_small_for_a_view_raises():
    # n=1: view A of first_second keeps nothing
    with pytest.raises(ConfigError):
        make_views("first_second", dict(NONE), 1)


# --------------------------------------------------------------------------- custom lists
def test_make_views_custom_two_views():
    name, views = make_views("odd_even", custom(a=[0, 2], b=[1, 3, 4]), 5)
    assert [(v.name, v.indices) for v in views] == [("A", (0, 2)), ("B", (1, 3, 4))]
    assert name == "custom-a0_2-b1_3_4"
    assert [v.dim for v in views] == [2, 3]


def test_make_views_custom_overrides_the_split_and_keeps_order():
    _, views = make_views("thirds", custom(a=[3, 0], b=[2], c=[1, 0]), 4)
    assert [(v.name, v.indices) for v in views] == [("A", (3, 0)), ("B", (2,)), ("C", (1, 0))]


def test_make_views_custom_four_views():
    name, views = make_views("full", custom(a=[0], b=[1], c=[2], d=[0, 1, 2]), 3)
    assert [v.name for v in views] == ["A", "B", "C", "D"]
    assert name == "custom-a0-b1-c2-d0_1_2"


@pytest.mark.parametrize(
    "given, n",
    [
        (dict(a=[0, 6], b=[1]), 6),  # out of range
        (dict(a=[0, 1], b=[11]), 11),  # out of range (== n)
        (dict(a=[-1, 2], b=[1]), 6),  # negative
        (dict(a=[0, 2, 2], b=[1]), 6),  # duplicated
        (dict(a=[], b=[1]), 6),  # empty
        (dict(a=[0], b=[]), 6),  # empty
        (dict(a=[0], c=[1]), 6),  # gap: a and c without b
        (dict(b=[0], c=[1]), 6),  # gap: no a
        (dict(a=[0], b=[1], d=[2]), 6),  # gap: no c
        (dict(a=[0]), 6),  # only one view
        (dict(a=[0, 1.0], b=[1]), 6),  # not an integer
        (dict(a=[True], b=[1]), 6),  # bool is not an index
    ],
)
def test_make_views_bad_custom_lists_raise(given, n):
    with pytest.raises(ConfigError) as exc:
        make_views("first_second", custom(**given), n)
    assert exc.value.key.startswith("views.")


def test_duplicated_index_error_names_the_key_and_duplicates():
    with pytest.raises(ConfigError) as exc:
        make_views("first_second", custom(a=[0, 1], b=[3, 2, 3]), 6)
    assert exc.value.key == "views.b"
    assert "[3]" in exc.value.why


def test_gap_error_names_the_last_given_key():
    with pytest.raises(ConfigError) as exc:
        make_views("first_second", custom(a=[0], c=[1]), 6)
    assert exc.value.key == "views.c"


# --------------------------------------------------------------------------- input maps
@pytest.fixture
def full():
    # (T=2, E=3, D=5) with distinct entries: value = 100 t + 10 e + d
    t, e, d = np.meshgrid(np.arange(2), np.arange(3), np.arange(5), indexing="ij")
    return (100 * t + 10 * e + d + 1).astype(np.float64)


def test_view_project_and_mask():
    v = View("A", (4, 1), 5)
    x = np.arange(5.0) + 1
    np.testing.assert_array_equal(v.project(x), [5.0, 2.0])
    np.testing.assert_array_equal(v.mask(), [0, 1, 0, 0, 1])
    assert v.mask().dtype == np.float32
    assert v.dim == 2


def test_view_input(full):
    inp = ViewInput(View("B", (0, 2, 3), 5))
    out = inp(full)
    assert inp.dim == 3
    assert out.shape == (2, 3, 3)
    np.testing.assert_array_equal(out, full[..., [0, 2, 3]])
    assert out[1, 2].tolist() == [121.0, 123.0, 124.0]
    rows = full.reshape(-1, 5)
    np.testing.assert_array_equal(inp.rows(rows, np.arange(6) % 3), rows[:, [0, 2, 3]])


def test_union_input_zeros_each_slots_dropped_coordinates(full):
    views = [View("A", (1, 3), 5), View("B", (0, 2, 4), 5)]
    inp = UnionInput(views, n_envs=3)
    assert inp.dim == 5
    out = inp(full)
    assert out.shape == full.shape
    # slot 0 -> A, slot 1 -> B, slot 2 -> A (i mod k)
    for t in range(2):
        np.testing.assert_array_equal(out[t, 0], [0, full[t, 0, 1], 0, full[t, 0, 3], 0])
        np.testing.assert_array_equal(out[t, 1], [full[t, 1, 0], 0, full[t, 1, 2], 0, full[t, 1, 4]])
        np.testing.assert_array_equal(out[t, 2], [0, full[t, 2, 1], 0, full[t, 2, 3], 0])
    rows = np.ones((4, 5))
    slots = np.array([1, 0, 2, 1])
    np.testing.assert_array_equal(
        inp.rows(rows, slots),
        [[1, 0, 1, 0, 1], [0, 1, 0, 1, 0], [0, 1, 0, 1, 0], [1, 0, 1, 0, 1]],
    )


def test_mask_input(full):
    inp = MaskInput(View("C", (2,), 5))
    assert inp.dim == 5
    out = inp(full)
    expected = np.zeros_like(full)
    expected[..., 2] = full[..., 2]
    np.testing.assert_array_equal(out, expected)
    np.testing.assert_array_equal(inp.rows(full.reshape(-1, 5), np.zeros(6, int)), expected.reshape(-1, 5))
