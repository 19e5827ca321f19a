"""Tests of codesign_nlp.model.inertia: dynamic parameters back to pin.Inertia, the zero-mass rule."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from codesign_nlp.exceptions import DesignError
from codesign_nlp.model.inertia import inertia_from_parameters


def test_positive_mass_round_trips():
    """A body with mass comes back with the same 10 dynamic parameters."""
    rng = np.random.default_rng(0)
    L = rng.normal(size=(3, 3))
    phi = pin.Inertia(1.7, rng.normal(size=3), L @ L.T + np.eye(3)).toDynamicParameters()
    np.testing.assert_allclose(inertia_from_parameters(phi, "body").toDynamicParameters(), phi, rtol=0, atol=1e-12)


def test_all_zero_parameters_give_the_zero_inertia():
    """Zero mass, first moment and rotational inertia: pin.Inertia.Zero() exactly."""
    inertia = inertia_from_parameters(np.zeros(10), "body")
    np.testing.assert_array_equal(inertia.toDynamicParameters(), pin.Inertia.Zero().toDynamicParameters())


def test_massless_body_keeps_its_rotational_inertia():
    """Zero mass and first moment: the rotational inertia about the origin is kept as given."""
    phi = np.array([0.0, 0.0, 0.0, 0.0, 0.3, 0.01, 0.2, 0.02, 0.03, 0.1])
    inertia = inertia_from_parameters(phi, "body")
    assert inertia.mass == 0.0
    np.testing.assert_array_equal(inertia.toDynamicParameters(), phi)


def test_unphysical_parameters_raise():
    """Zero mass with a first moment, or a negative mass, raises DesignError naming the body."""
    with pytest.raises(DesignError, match="wheel has zero mass but a non-zero first moment"):
        inertia_from_parameters(np.array([0.0, 0.1, 0, 0, 0, 0, 0, 0, 0, 0]), "wheel")
    with pytest.raises(DesignError, match="wheel has mass -1 kg"):
        inertia_from_parameters(np.array([-1.0, 0, 0, 0, 1, 0, 1, 0, 0, 1]), "wheel")
