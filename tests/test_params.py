"""Parameters and config files: round trips and one-line errors for bad input."""

from __future__ import annotations

import math
import re
from dataclasses import replace

import pytest

from flexarm import Arm, ConfigError, Hub, Link, Payload, load_arm, preset


def test_preset_matches_design_section_1():
    arm = preset("quanser-2dsfl")
    assert arm.links[0].EI == pytest.approx(2.6905, rel=1e-4)
    assert arm.links[1].EI == pytest.approx(0.46141, rel=1e-4)
    # the reflected rotors Kg^2 Jm on the joint angles, the output fixtures on the links'
    assert arm.hubs[0].inertia + arm.hubs[0].rotor_inertia == pytest.approx(0.0635, rel=1e-3)
    assert arm.hubs[1].inertia + arm.hubs[1].rotor_inertia == pytest.approx(0.00302, rel=1e-3)
    assert arm.hubs[1].rotor_inertia == pytest.approx(50**2 * 1.03e-6, rel=1e-12)
    assert arm.hubs[1].mass == pytest.approx(1.3675, rel=1e-9)
    assert arm.payload.inertia == pytest.approx(3.25e-5, rel=1e-2)
    # what link 1 carries: all of stage 2 (Quanser's M12 = 1.578 kg)
    assert arm.tip_loads()[0][0] == pytest.approx(1.578, rel=1e-12)


def test_toml_round_trip(tmp_path):
    arm = preset("quanser-2dsfl")
    path = tmp_path / "arm.toml"
    arm.save(path)
    assert load_arm(path) == arm


@pytest.mark.parametrize(
    "x",
    # 17 significant digits from 1e6 to 1e16 (16 were written there, and -3254637644799003.5 read back
    # as -3254637644799004.0), the ends of the plain range, subnormals, exact powers, inf and nan
    [-3254637644799003.5, 1234567.8901234567, 9.999999999999998e15, 1e6, 1e-4, 9.99999999999999e-5,
     5e-324, 2.2250738585072014e-308, 1.7976931348623157e308, 2e11, 1e4, 0.0, -0.0, 0.1,
     math.inf, -math.inf],
)  # fmt: skip
def test_a_float_written_to_toml_reads_back_exactly(x):
    import tomllib

    from flexarm._io import toml_value

    text = toml_value(x)
    back = tomllib.loads(f"a = {text}")["a"]
    assert back == x and math.copysign(1.0, back) == math.copysign(1.0, x), text
    assert math.isnan(tomllib.loads(f"a = {toml_value(math.nan)}")["a"])


def _write(tmp_path, text):
    p = tmp_path / "arm.toml"
    p.write_text(text)
    return p


GOOD_LINK = "[[links]]\nlength = 0.2\nmass = 0.05\nflexural_rigidity = 0.46\n"
GOOD_HUB = "[[hubs]]\ninertia = 0.003\n"


@pytest.mark.parametrize(
    "field,value,match",
    [
        ("length", 0.0, r"length = 0.0: must be > 0"),
        ("length", -0.2, r"length = -0.2: must be > 0"),
        ("mass", -1.0, r"mass = -1.0: must be > 0"),
        ("flexural_rigidity", 0.0, r"flexural_rigidity = 0.0: must be > 0"),
        ("length", math.nan, r"length = nan: must be finite"),
        ("mass", math.inf, r"mass = inf: must be finite"),
        ("modes", -1, r"modes = -1: must be an integer >= 0"),
        ("modes", 1.5, r"modes = 1.5: must be an integer >= 0"),
        ("damping_ratio", -0.1, r"damping_ratio = -0.1: must be >= 0"),
    ],
)
def test_bad_link_values(field, value, match):
    kw = dict(length=0.2, mass=0.05, flexural_rigidity=0.46)
    kw[field] = value
    with pytest.raises(ConfigError, match=match) as exc:
        Link(**kw)
    assert "\n" not in str(exc.value)


def test_bad_hub_and_payload_values():
    with pytest.raises(ConfigError, match=r"hub.inertia = -1.0: must be >= 0"):
        Hub(inertia=-1.0)
    with pytest.raises(ConfigError, match=r"payload.mass = nan: must be finite"):
        Payload(mass=math.nan)


def test_stiffness_given_twice_or_not_at_all():
    with pytest.raises(ConfigError, match=r"missing: youngs_modulus, width, thickness"):
        Link(length=0.2, mass=0.05)
    with pytest.raises(ConfigError, match=r"not both"):
        Link(length=0.2, mass=0.05, flexural_rigidity=1.0, youngs_modulus=2e11, width=0.01)


def test_hub_count_must_match_links():
    link = Link(length=0.2, mass=0.05, flexural_rigidity=0.46)
    with pytest.raises(ConfigError, match=r"2 hubs for 1 links"):
        Arm(links=(link,), hubs=(Hub(inertia=0.1), Hub(inertia=0.1)))
    with pytest.raises(ConfigError, match=r"at least one link"):
        Arm(links=(), hubs=())


def test_base_hub_has_no_housing():
    link = Link(length=0.2, mass=0.05, flexural_rigidity=0.46)
    with pytest.raises(ConfigError, match=r"hubs\[0\].housing_inertia = 0.1: must be 0"):
        Arm(links=(link,), hubs=(Hub(inertia=0.1, housing_inertia=0.1),))


def test_misspelled_toml_key_lists_valid_ones(tmp_path):
    p = _write(tmp_path, GOOD_LINK.replace("mass", "mas") + GOOD_HUB)
    with pytest.raises(
        ConfigError,
        match=r"unknown key in links\[0\]: 'mas' \(did you mean 'mass'\?\); "
        r"valid: damping_ratio, flexural_rigidity, length, mass",
    ):
        load_arm(p)


def test_unknown_top_level_key(tmp_path):
    p = _write(tmp_path, GOOD_LINK + GOOD_HUB + "[payloads]\nmass = 1.0\n")
    with pytest.raises(ConfigError, match=r"'payloads' \(did you mean 'payload'\?\)"):
        load_arm(p)


def test_bad_value_in_file_names_the_table(tmp_path):
    p = _write(tmp_path, GOOD_LINK + GOOD_LINK.replace("0.05", "-0.05") + GOOD_HUB + GOOD_HUB)
    with pytest.raises(ConfigError, match=rf"^{re.escape(str(p))}: links\[1\].mass = -0.05: must be > 0$"):
        load_arm(p)


def test_hub_count_mismatch_in_file(tmp_path):
    p = _write(tmp_path, GOOD_LINK + GOOD_LINK + GOOD_HUB)
    with pytest.raises(ConfigError, match=r"1 hubs for 2 links"):
        load_arm(p)


def test_toml_syntax_error_has_line_and_column(tmp_path):
    p = _write(tmp_path, GOOD_LINK + "length = = 3\n")
    with pytest.raises(ConfigError, match=r"invalid TOML: .*line 5, column"):
        load_arm(p)


def test_missing_file():
    with pytest.raises(ConfigError, match=r"nope.toml: no such file"):
        load_arm("nope.toml")


def test_missing_required_key(tmp_path):
    p = _write(tmp_path, "[[links]]\nmass = 0.05\nflexural_rigidity = 0.4\n" + GOOD_HUB)
    with pytest.raises(ConfigError, match=r"links\[0\]: missing required key\(s\) length"):
        load_arm(p)


def test_unknown_preset_lists_presets():
    msg = r"unknown preset 'quanser-2dsf' \(did you mean 'quanser-2dsfl'\?\); valid: quanser-2dsfl"
    with pytest.raises(ConfigError, match=msg):
        preset("quanser-2dsf")


def test_with_modes_changes_every_link():
    arm = preset("quanser-2dsfl").with_modes(3)
    assert arm.n_modes == (3, 3)
    assert replace(arm.links[0], modes=2) == preset("quanser-2dsfl").links[0]


@pytest.mark.parametrize(
    "field,value,match",
    [
        ("length", 1e300, r"links\[0\].length = 1e\+300: must be between 0.0001 and 1000 m$"),
        ("mass", 1e-300, r"links\[0\].mass = 1e-300: must be between 1e-09 and 1e\+06 kg$"),
        ("flexural_rigidity", 10**400, r"flexural_rigidity = 1000.* ...: must be finite$"),
        ("damping_ratio", 1e300, r"damping_ratio = 1e\+300: must be 0 or between 1e-09 and 10 -$"),
        ("modes", [2], r"links\[0\].modes = \[2\]: must be an integer >= 0$"),
        ("length", "0.2", r"links\[0\].length = '0.2': must be a real number$"),
        ("length", {"m": 0.2}, r"links\[0\].length = \{'m': 0.2\}: must be a real number$"),
    ],
)
def test_out_of_range_and_wrong_type_values_in_a_file(tmp_path, field, value, match):
    """Every quantity has a stated SI range (params.LIMITS): 1e300 or 1e-300 is refused in one line
    that names the file, the table, the key and the range, before the model can overflow."""
    from flexarm._io import parse_toml

    link = parse_toml(GOOD_LINK, "link")["links"][0]
    link[field] = value
    p = tmp_path / "arm.toml"
    p.write_text("[[links]]\n" + "".join(f"{k} = {_toml(v)}\n" for k, v in link.items()) + GOOD_HUB)
    with pytest.raises(ConfigError, match=rf"^{re.escape(str(p))}: .*{match}") as exc:
        load_arm(p)
    assert "\n" not in str(exc.value) and len(str(exc.value)) < 300


def _toml(v):
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} = {_toml(x)}" for k, x in v.items()) + "}"
    if isinstance(v, list):
        return "[" + ", ".join(_toml(x) for x in v) + "]"
    return f'"{v}"' if isinstance(v, str) else repr(v)


def test_zero_is_allowed_where_nonnegative_but_tiny_values_are_not():
    assert Hub(inertia=0.0, mass=0.0).inertia == 0.0
    # found by tests/test_fuzz.py: a damping ratio of 1e-204 made scipy's eig (ggev) fail to converge
    with pytest.raises(ConfigError, match=r"damping_ratio = 9.9e-204: must be 0 or between 1e-09 and 10 -"):
        Link(length=0.2, mass=0.05, flexural_rigidity=0.46, damping_ratio=9.9e-204)
    with pytest.raises(
        ConfigError, match=r"hub.inertia = 1e-300: must be 0 or between 1e-15 and 1e\+06 kg m\^2"
    ):
        Hub(inertia=1e-300)
    with pytest.raises(
        ConfigError, match=r"EI = youngs_modulus width thickness\^3 / 12 = 8.33333e-16 N m\^2"
    ):
        Link(length=0.2, mass=0.05, youngs_modulus=1.0, width=1e-5, thickness=1e-3)


@pytest.mark.parametrize(
    "raw,match",
    [
        (b"[[links]]\nlength = 0.2 # caf\xe9\n", r"not UTF-8 text: byte 0xe9 at offset 28 \(line 2\)"),
        (b"\xff\xfe[\x00[\x00", r"not UTF-8 text: byte 0xff at offset 0 \(line 1\)"),
        (b"a = " + b"[" * 5000 + b"]" * 5000 + b"\n", r"nested more than 16 deep; the limit is 16$"),
        (b"a = " + b"[" * 17 + b"]" * 17 + b"\n", r"nested more than 16 deep; the limit is 16$"),
        (b"a = " + b"9" * 5000 + b"\n", r"invalid TOML: Exceeds the limit \(4300 digits\)"),
    ],
)
def test_unreadable_bytes_are_one_line(tmp_path, raw, match):
    p = tmp_path / "arm.toml"
    p.write_bytes(raw)
    with pytest.raises(ConfigError, match=match) as exc:
        load_arm(p)
    assert str(exc.value).startswith(str(p)) and "\n" not in str(exc.value)


def test_a_byte_order_mark_is_dropped(tmp_path):
    arm = preset("quanser-2dsfl")
    p = tmp_path / "arm.toml"
    p.write_bytes(b"\xef\xbb\xbf" + arm.to_toml().encode())
    assert load_arm(p) == arm


def test_files_that_are_not_regular_or_too_large_are_refused_unread(tmp_path):
    big = tmp_path / "big.toml"
    with big.open("wb") as fh:  # sparse: 11 MB that are never read
        fh.truncate(11 * 2**20)
    for path, match in (
        (tmp_path, r"is a directory; give a file$"),
        ("/dev/zero", r"^/dev/zero: not a regular file \(a device, pipe or socket\); give a file$"),
        (big, r"big.toml: 11 MB; the limit for this file is 10 MB$"),
    ):
        with pytest.raises(ConfigError, match=match):
            load_arm(path)


def test_a_name_with_control_characters_round_trips():
    arm = replace(preset("quanser-2dsfl"), name='a\x1fb"c\\d\ne\x7f')
    from flexarm._io import parse_toml
    from flexarm.params import arm_from_dict

    assert arm_from_dict(parse_toml(arm.to_toml(), "x")) == arm
