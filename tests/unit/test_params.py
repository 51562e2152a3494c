"""The parameter file loads, matches SPEC section 1, and bad files are refused by key."""

import dataclasses

import pytest
import yaml

from quad_model import ParameterError, load_params
from quad_model.params import default_params_path


def test_spec_values_at_full_precision(params):
    assert params.kw == 4.36301076e-08
    assert params.kr2 == 4.10923364e-07
    assert params.Iz == 0.002054
    assert params.tau == 0.06
    assert params.limits("hover").w_min == 5000.0
    assert params.limits("waypoint").w_max == 12000.0


def test_params_are_immutable(params):
    with pytest.raises(dataclasses.FrozenInstanceError):
        params.kw = 1.0
    with pytest.raises(TypeError):
        params.rotor_limits["hover"] = None


def _write(tmp_path, mutate):
    data = yaml.safe_load(default_params_path().read_text())
    mutate(data)
    path = tmp_path / "bebop.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.parametrize("mutate, words", [
    (lambda d: d.pop("kq"), ["kq: required key missing"]),
    (lambda d: d.update(kqq=1.0), ["kqq: unknown key", "did you mean"]),
    (lambda d: d.update(kp="fast"), ["kp:", "number", "'fast'"]),
    (lambda d: d.update(tau=True), ["tau:", "number"]),
    (lambda d: d.update(Ix=-1.0), ["Ix:", "greater than 0", "-1.0"]),
    (lambda d: d.update(kz=float("nan")), ["kz:", "finite"]),
    (lambda d: d["rotor_limits"].update(hover=[9000.0, 5000.0]), ["rotor_limits.hover"]),
    (lambda d: d["rotor_limits"].update(hover=[5000.0]), ["rotor_limits.hover"]),
])
def test_bad_entries_name_the_key(tmp_path, mutate, words):
    path = _write(tmp_path, mutate)
    with pytest.raises(ParameterError) as err:
        load_params(path)
    for word in words:
        assert word in str(err.value)
    assert str(path) in str(err.value)
    assert "\n" not in str(err.value)


def test_malformed_yaml_and_missing_file(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("kx: [1, 2\n  ky: :")
    with pytest.raises(ParameterError, match="malformed YAML"):
        load_params(bad)
    with pytest.raises(ParameterError, match="cannot read"):
        load_params(tmp_path / "nope.yaml")
    lst = tmp_path / "list.yaml"
    lst.write_text("- 1\n- 2\n")
    with pytest.raises(ParameterError, match="mapping"):
        load_params(lst)


def test_unknown_limits_name(params):
    with pytest.raises(ParameterError, match="'race'"):
        params.limits("race")


def test_a_config_file_is_found_in_an_installed_prefix_or_named_with_every_place_looked(tmp_path, monkeypatch):
    from quad_model.config_files import find_config

    installed = tmp_path / "prefix" / "share" / "some_pkg" / "config" / "some.yaml"
    installed.parent.mkdir(parents=True)
    installed.write_text("a: 1\n")
    fake_module = tmp_path / "src" / "some_pkg" / "module.py"   # no config/ beside its package
    monkeypatch.setenv("AMENT_PREFIX_PATH", f"{tmp_path / 'nowhere'}:{tmp_path / 'prefix'}")
    assert find_config("some_pkg", "some.yaml", str(fake_module), ParameterError) == installed
    monkeypatch.setenv("AMENT_PREFIX_PATH", "")
    with pytest.raises(ParameterError, match=r"some.yaml not found; looked in .*share/some_pkg/config/some.yaml"):
        find_config("some_pkg", "some.yaml", str(fake_module), ParameterError)
