"""The layout: the library holds the library, the repository's tools live beside it, and names
that moved still resolve (with a DeprecationWarning) where a user's code would otherwise break."""

from __future__ import annotations

import importlib.util

import pytest

from haptic_gym import splits, task


def test_the_repository_tools_are_not_in_the_library():
    for module in ("haptic_gym.bench", "haptic_gym.reporting"):
        assert importlib.util.find_spec(module) is None, module
    assert importlib.util.find_spec("baselines.bench") is not None


@pytest.mark.parametrize("name", ["SPLITS", "FixedSampler", "RandomizedWallSampler",
                                  "RANDOMIZED_RANGES", "VALIDATION_BANDS", "check_split",
                                  "split_of"])
def test_the_splits_moved_out_of_the_task_and_still_resolve_with_a_warning(name):
    with pytest.warns(DeprecationWarning, match=f"haptic_gym.splits.{name}"):
        moved = getattr(task, name)
    assert moved is getattr(splits, name)


def test_the_registry_alias_of_the_law_names_still_resolves():
    from haptic_gym import passivity
    from haptic_gym.laws import pc_names

    with pytest.warns(DeprecationWarning, match="haptic_gym.laws.pc_names"):
        assert passivity.PC_NAMES == pc_names()
    with pytest.raises(AttributeError, match="no attribute"):
        _ = task.no_such_name
