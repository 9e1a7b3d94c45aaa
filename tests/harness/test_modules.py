"""Modules under test: loaded by import path, checked against the sensor contract at load."""
from __future__ import annotations

import textwrap

import pytest

from harness.errors import ContractError
from harness.experiment.modules import (
    build_module,
    check_modules,
    load_factory,
    parse_module_option,
)
from harness.experiment.spec import ModulesSpec


@pytest.fixture
def user_pkg(tmp_path, monkeypatch):
    """A user's package on the path, with good and bad factories (as a company's code would be)."""
    pkg = tmp_path / "usermods"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "good.py").write_text(textwrap.dedent("""
        class Sway:
            def __init__(self, calibration, mode="refined"):
                self.mode = mode
            def measure(self, frame):
                return 0.0

        def make_stereo(calibration, *, mode="refined"):
            class S:
                def measure(self, first, second):
                    return None
            return S()

        def make_without_measure(calibration, mode="refined"):
            return object()

        def make_that_raises(calibration, mode="refined"):
            raise ValueError("needs a calibration")

        class NoMode:
            def __init__(self, calibration):
                pass
            def measure(self, frame):
                return 0.0

        class NoMeasure:
            def __init__(self, calibration, mode="refined"):
                pass

        class TwoFrames:
            def __init__(self, calibration, mode="refined"):
                pass
            def measure(self, first, second):
                return 0.0

        VERSION = "1"
    """))
    (pkg / "broken.py").write_text("import math\nraise RuntimeError('licence server unreachable')\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    return "usermods"


def test_loads_the_project_modules_and_a_users_class():
    assert load_factory("sensors.stereo:MotionStereo", role="stereo").__name__ == "MotionStereo"
    assert load_factory("sensors.sway:RopeSwaySensor", role="sway").__name__ == "RopeSwaySensor"


def test_loads_a_users_factory_and_builds_it(user_pkg):
    cls = load_factory(f"{user_pkg}.good:Sway", role="sway")
    assert build_module(f"{user_pkg}.good:Sway", None, mode="paper", role="sway").mode == "paper"
    assert cls.__name__ == "Sway"
    assert build_module(f"{user_pkg}.good:make_stereo", None, mode="refined", role="stereo") is not None


@pytest.mark.parametrize("path, role, message", [
    ("usermods.good", "sway", "not an import path 'package.module:Factory'"),
    ("nosuchpkg.sway:Sensor", "sway", "cannot import 'nosuchpkg.sway' (no module named 'nosuchpkg')"),
    ("usermods.nothere:Sensor", "sway", "cannot import 'usermods.nothere'"),
    ("usermods.broken:Sensor", "sway", "importing 'usermods.broken' raised RuntimeError: licence server unreachable"),
    ("usermods.good:Swy", "sway", "usermods.good has no attribute 'Swy' (did you mean 'Sway'?)"),
    ("usermods.good:VERSION", "sway", "is a str, not a callable factory"),
    ("usermods.good:NoMode", "sway", "cannot be called as Factory(calibration, mode=...)"),
    ("usermods.good:NoMeasure", "sway", "the sway module has no measure method"),
    ("usermods.good:TwoFrames", "sway", "cannot be called as measure(frame) (the sway contract)"),
    ("usermods.good:Sway", "stereo", "cannot be called as measure(first, second) (the stereo contract)"),
])
def test_contract_problems_are_named_at_load(user_pkg, path, role, message):
    with pytest.raises(ContractError) as e:
        load_factory(path, role=role)
    assert str(e.value).startswith(f"modules.{role} = {path!r}: ")
    assert message in str(e.value)


def test_what_only_building_shows(user_pkg):
    with pytest.raises(ContractError, match="has no measure method"):
        build_module(f"{user_pkg}.good:make_without_measure", None, mode="refined", role="sway")
    with pytest.raises(ContractError, match=r"Factory\(calibration, mode='refined'\) raised ValueError: needs a calibration"):
        build_module(f"{user_pkg}.good:make_that_raises", None, mode="refined", role="sway")


def test_check_modules_lists_every_failing_module_once(user_pkg):
    specs = [ModulesSpec(stereo="nosuch.a:B", sway="usermods.good:Swy"),
             ModulesSpec(stereo="nosuch.a:B", sway="usermods.good:Sway")]
    with pytest.raises(ContractError) as e:
        check_modules(specs)
    msg = str(e.value)
    assert msg.startswith("2 modules under test fail the contract")
    assert msg.count("nosuch.a:B") == 1 and "'Swy'" in msg
    ok = check_modules([ModulesSpec(stereo="sensors.stereo:MotionStereo", sway="usermods.good:Sway")])
    assert set(ok) == {("stereo", "sensors.stereo:MotionStereo"), ("sway", "usermods.good:Sway")}


def test_module_option_is_an_override():
    assert parse_module_option("sway=mycompany.sway:Sensor") == 'modules.sway="mycompany.sway:Sensor"'
    with pytest.raises(ContractError, match="ROLE one of stereo, sway"):
        parse_module_option("tracker=x:Y")
