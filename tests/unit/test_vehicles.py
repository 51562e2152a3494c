"""Vehicles as data: every shipped vehicle file validates, a bad one is refused in one line naming the
key, the Bebop's numbers are exactly those of before the vehicle files, the content hash follows the
coefficients, and the Crazyflie has a hover trim inside its rotor limits."""

import dataclasses
import math

import pytest
import yaml

from quad_model import ParameterError, VehicleParams, load_params, vehicle_names
from quad_model.params import vehicle_path
from quad_model.trim import hover_command, hover_rpm

#: load_params() field by field as it was before config/vehicles (captured from the old bebop.yaml)
BEBOP_BEFORE = dict(
    gravity=9.81, kx=1.07933887e-05, ky=9.65250793e-06, kw=4.36301076e-08, kz=2.7862899e-05,
    kh=0.0625501332, Ix=0.000906, Iy=0.001242, Iz=0.002054, kp=1.4119331e-09, kpv=-0.00797101848,
    kq=1.21601884e-09, kqv=0.0129263739, kr1=2.57035545e-06, kr2=4.10923364e-07, krr=0.000812932607,
    tau=0.06, mass=0.38,
)
BEBOP_LIMITS_BEFORE = {"hover": (5000.0, 10000.0), "waypoint": (3000.0, 12000.0)}


def test_the_shipped_vehicles_are_the_bebop_and_the_crazyflie():
    assert {"bebop", "crazyflie"} <= set(vehicle_names())


@pytest.mark.parametrize("name", vehicle_names())
def test_every_shipped_vehicle_file_validates_and_names_itself(name):
    p = load_params(vehicle=name)
    assert isinstance(p, VehicleParams)
    assert p.name == name and vehicle_path(name).stem == name
    assert len(p.content_hash) == 12 and int(p.content_hash, 16) >= 0
    assert set(p.rotor_limits) >= {"hover", "waypoint"}


def test_the_bebop_equals_its_numbers_of_before_exactly():
    for p in (load_params(), load_params(vehicle="bebop"), load_params(vehicle_path("bebop"))):
        now = {f.name: getattr(p, f.name) for f in dataclasses.fields(p)
               if f.name not in ("rotor_limits", "name", "content_hash")}
        assert now == BEBOP_BEFORE
        assert {k: (v.w_min, v.w_max) for k, v in p.rotor_limits.items()} == BEBOP_LIMITS_BEFORE
        assert p.name == "bebop"


def test_a_path_and_a_vehicle_name_together_are_refused():
    with pytest.raises(ParameterError, match="not both"):
        load_params(vehicle_path("bebop"), vehicle="bebop")


def test_an_unknown_vehicle_name_gets_the_closest_one():
    with pytest.raises(ParameterError, match=r"no vehicle named 'crazyfly'; did you mean 'crazyflie'\?"):
        load_params(vehicle="crazyfly")


def _write(tmp_path, mutate, name="crazyflie"):
    data = yaml.safe_load(vehicle_path(name).read_text())
    mutate(data)
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.parametrize("mutate, line", [
    (lambda d: d.update(kwq=d.pop("kw")), "kwq: unknown key; did you mean 'kw'?"),
    (lambda d: d.pop("Iz"), "Iz: required key missing"),
    (lambda d: d.update(kz=float("nan")), "kz: input should be a finite number"),
    (lambda d: d.update(mass=-0.027), "mass: input should be greater than 0, got -0.027"),
    (lambda d: d.update(tau="0.03"), "tau: input should be a valid number, got '0.03'"),
    (lambda d: d.update(kp=True), "kp: input should be a valid number, got True"),
    (lambda d: d.update(kh=-1.0), "kh: input should be greater than or equal to 0, got -1.0"),
    (lambda d: d["rotor_limits"].update(hover=[19500.0, 9500.0]), "rotor_limits.hover: needs w_min < w_max"),
    (lambda d: d["rotor_limits"].update(hover=[9500.0]), "rotor_limits.hover: list should have at least 2 items"),
    (lambda d: d.update(name="Crazy Flie"), "name: string should match pattern"),
])
def test_schema_errors_are_one_line_naming_the_file_and_the_key(tmp_path, mutate, line):
    path = _write(tmp_path, mutate)
    with pytest.raises(ParameterError) as err:
        load_params(path)
    msg = str(err.value)
    assert msg.startswith(f"{path}: ") and line in msg, msg
    assert "\n" not in msg


def test_the_content_hash_follows_the_coefficients_not_the_layout(tmp_path):
    base = load_params(vehicle="crazyflie")
    same = load_params(_write(tmp_path, lambda d: d.update(description="rewritten, comments dropped")))
    assert same.content_hash == base.content_hash
    changed = load_params(_write(tmp_path, lambda d: d.update(kw=d["kw"] * 1.001)))
    assert changed.content_hash != base.content_hash
    limits = load_params(_write(tmp_path, lambda d: d["rotor_limits"].update(hover=[9000.0, 19500.0])))
    assert limits.content_hash != base.content_hash
    assert load_params(vehicle="bebop").content_hash != base.content_hash


def test_a_shipped_vehicle_file_must_carry_its_own_name(tmp_path, monkeypatch):
    import quad_model.params as params_mod

    wrong = _write(tmp_path, lambda d: d.update(name="bebop"))
    monkeypatch.setattr(params_mod, "vehicle_path", lambda name: wrong)
    params_mod._load_shipped.cache_clear()
    try:
        with pytest.raises(ParameterError, match="names itself 'bebop'"):
            params_mod.load_params(vehicle="crazyflie")
    finally:
        params_mod._load_shipped.cache_clear()


def test_the_crazyflie_hovers_inside_its_rotor_limits():
    p = load_params(vehicle="crazyflie")
    w = hover_rpm(p)
    assert w == pytest.approx(14480.0, abs=1.0)          # sqrt(m g / (4 CT)), CT = 3.1582e-10 N/rpm^2
    for name in ("hover", "waypoint"):
        lim = p.limits(name)
        assert lim.w_min < w < lim.w_max
        assert 0.3 < hover_command(p, lim) < 0.7
    assert hover_command(p, p.limits("hover")) == pytest.approx(0.5, abs=0.01)
    # the derivation of docs/model.md, number by number
    ct, m, arm, rad = 3.1582e-10, 0.027, 0.046, 2.0 * math.pi / 60.0
    assert p.kw == pytest.approx(ct / m, rel=1e-8)
    assert p.kp == p.kq == pytest.approx(ct * arm / math.sqrt(2.0), rel=1e-8)
    assert p.kr1 == pytest.approx(2.0 * 0.005964552 * ct * w, rel=1e-6)
    assert p.kx == p.ky == pytest.approx(9.1785e-7 * rad / m, rel=1e-8)
    assert p.kz == pytest.approx(10.311e-7 * rad / m, rel=1e-8)
