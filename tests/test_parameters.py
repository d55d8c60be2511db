"""Invalid parameters raise an error naming the parameter, its value and the allowed range."""
import pytest

from rotor_fmu.parameters import ParameterError, RotorParameters


@pytest.mark.parametrize("name,value,fragment", [
    ("radius", -1.0, "(0.0, 100.0]"), ("n_blades", 0, "[1, 64]"), ("n_blades", 2.5, "[1, 64]"),
    ("EI_flap", float("nan"), "EI_flap"), ("fidelity", "spectral", "'rigid', 'modal', 'fe'"),
    ("flap_hinge", "hinged", "'free', 'locked'"), ("max_step", 0.0, "[1e-07, 1.0]"),
    ("structural_damping", 2.0, "[0.0, 1.0]"), ("stiffening", "yes", "True, False")])
def test_invalid_value_names_parameter_value_and_range(name, value, fragment):
    with pytest.raises(ParameterError) as err:
        RotorParameters(**{name: value})
    msg = str(err.value)
    assert f"'{name}'" in msg and repr(value) in msg and fragment in msg
    assert err.value.name == name


def test_hub_radius_must_be_inside_the_rotor():
    with pytest.raises(ParameterError, match="hub_radius"):
        RotorParameters(hub_radius=6.0)


def test_rotor_inertia_must_exceed_the_blades():
    with pytest.raises(ParameterError, match="rotor_inertia.*polar inertia"):
        RotorParameters(rotor_inertia=1000.0)


def test_defaults_carry_units_and_provenance():
    rows = {r["name"]: r for r in RotorParameters.describe()}
    assert rows["omega0"]["unit"] == "rad/s" and rows["omega0"]["default"] == 36.63
    assert rows["rotor_inertia"]["default"] == 6726.0 and "paper" in rows["rotor_inertia"]["provenance"]
    assert all(r["description"] and r["provenance"] for r in rows.values())


def test_too_many_modes():
    from rotor_fmu.rotor import RotorModel
    with pytest.raises(ParameterError, match="n_modes"):
        RotorModel(RotorParameters(n_elements=1, n_modes=20))
