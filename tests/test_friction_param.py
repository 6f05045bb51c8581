"""Density control by friction (REFD) sets the parameter the tangential law declares as its
friction angle (``FRICTION`` in the effect module), not a hard-coded name."""
from __future__ import annotations

import pytest

from liquefy import effects
from liquefy.laws import ContactModel
from liquefy.compression import with_friction


def test_coulomb_declares_its_friction_angle():
    m = ContactModel(params={"friction_deg": 25.0})
    assert m.friction_param == "friction_deg"
    assert with_friction(m, 12.0).params["friction_deg"] == 12.0


def test_refd_sets_whatever_parameter_the_tangential_law_declares(monkeypatch):
    module = effects.get("tangential", "coulomb").module
    # pretend the law's friction were another of the model's parameters: with_friction follows the declaration
    monkeypatch.setattr(module, "FRICTION", "stiffness_ratio")
    m = ContactModel(params={"friction_deg": 25.0, "stiffness_ratio": 0.1})
    out = with_friction(m, 0.3)
    assert out.params["stiffness_ratio"] == 0.3 and out.params["friction_deg"] == 25.0


def test_a_tangential_law_without_a_friction_angle_is_named(monkeypatch):
    module = effects.get("tangential", "coulomb").module
    monkeypatch.delattr(module, "FRICTION")
    with pytest.raises(ValueError, match="'coulomb' declares no friction parameter"):
        ContactModel().friction_param
