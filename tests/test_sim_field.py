"""The sim's field-model factory: every `sim.field_model` value the config accepts builds
the model it names, and the older name `auto` still builds the tabulated charge model."""

from __future__ import annotations

import numpy as np
import pytest

from virgort.config import VirgoConfig, with_overrides
from virgort.sim.field import (
    LawFieldModel,
    MagneticsFieldModel,
    TabulatedFieldModel,
    make_field_model,
)


def _model(name: str):
    return make_field_model(with_overrides(VirgoConfig(), {"sim": {"field_model": name}}))


@pytest.mark.parametrize(("name", "kind"), [
    ("model", TabulatedFieldModel),
    ("auto", TabulatedFieldModel),
    ("model_exact", MagneticsFieldModel),
    ("law", LawFieldModel),
])
def test_each_choice_builds_the_model_it_names(name: str, kind: type) -> None:
    """`model`/`auto` → the cached charge model, `model_exact` → the charge model itself,
    `law` → eq. (6); none falls back silently to another."""
    assert type(_model(name)) is kind


def test_auto_reads_the_same_field_as_model() -> None:
    """A config file that still says `auto` sees exactly the field `model` gives: same
    tables (same key), same numbers, for a box, a wall and another robot."""
    auto, model = _model("auto"), _model("model")
    for fm in (auto, model):
        assert isinstance(fm, TabulatedFieldModel)
    assert np.array_equal(auto.box((0.07, 0.01), 0.08, 0.3), model.box((0.07, 0.01), 0.08, 0.3))
    assert np.array_equal(auto.wall(0.05, 0.2), model.wall(0.05, 0.2))
    assert np.array_equal(auto.robot((0.1, 0.02), 1.0), model.robot((0.1, 0.02), 1.0))
    assert np.linalg.norm(auto.wall(0.05, 0.2)) > 0.0


def test_the_default_is_the_tabulated_charge_model() -> None:
    """With no setting the world uses the cached charge model."""
    assert VirgoConfig().sim.field_model == "model"
    assert isinstance(make_field_model(VirgoConfig()), TabulatedFieldModel)
