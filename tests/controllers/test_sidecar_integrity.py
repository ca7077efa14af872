"""Stored designs tied to their data: the stamp, every sidecar field checked, the TOML import too.

A design loads exactly as stamped or not at all: swapped or edited ``.npz`` files, edited or
bit-flipped sidecars and out-of-range parameters are refused in one line that names the files
and the fix (re-synthesize, or ``python -m testbed stamp``).
"""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
import scipy.io

from controllers import registry
from controllers.lti.matlab import load_mat
from controllers.lti.sidecar import INTEGRITY, MAX_MARGIN_M, check_margin
from controllers.lti.spec import LTISpec, load_lti, stamp_sidecar
from controllers.registry import SYNTHESIZED_DIR, make_controller
from testbed.cli import main
from testbed.design.stored import load_analysis
from testbed.errors import ControllerError

DESIGNS = ("mu", "hinf", "dsa_mu", "dsa_mu_literal", "dsa_mu_task")
REGIMES = ("paper_fast", "paper_soft", "paper_torque")


def _copy(folder: Path, *names: str, root: Path = SYNTHESIZED_DIR) -> Path:
    """Copies of stored designs (all three files each) in ``folder``."""
    folder.mkdir(parents=True, exist_ok=True)
    for name in names:
        for suffix in (".npz", ".json", ".plant.npz"):
            shutil.copy(root / f"{name}{suffix}", folder / f"{name}{suffix}")
    return folder


def _same(a: LTISpec, b: LTISpec) -> bool:
    return (all(np.array_equal(getattr(a, k), getattr(b, k)) for k in "ABCD")
            and (a.dt, a.name, a.command_level, a.inputs, a.feedforward, a.input_params)
            == (b.dt, b.name, b.command_level, b.inputs, b.feedforward, b.input_params)
            and json.dumps(a.metadata, sort_keys=True) == json.dumps(b.metadata, sort_keys=True))


def test_every_shipped_sidecar_is_stamped_and_its_files_match() -> None:
    sides = sorted(p for p in SYNTHESIZED_DIR.rglob("*.json") if p.with_suffix(".npz").is_file())
    expected = [SYNTHESIZED_DIR / f"{n}.json" for n in DESIGNS]
    expected += [SYNTHESIZED_DIR / r / f"{n}.json" for r in REGIMES
                 for n in ("mu", "hinf", "dsa_mu", "dsa_mu_task")]
    assert set(expected) <= set(sides) and len(expected) == 17  # new designs are checked too
    for side in sides:
        stamp = json.loads(side.read_text())[INTEGRITY]
        assert stamp["plant_npz_sha256"] is not None, side
        spec = load_lti(side, plant=True)
        assert spec.name == side.stem
    assert main(["stamp", "--check", str(SYNTHESIZED_DIR)]) == 0


@pytest.mark.parametrize("a, b", [("mu", "hinf"), ("dsa_mu", "dsa_mu_task"),
                                  ("mu", "dsa_mu_literal")])
def test_swapped_npz_files_are_refused_naming_both_files(tmp_path: Path, a: str, b: str,
                                                         monkeypatch, capsys) -> None:
    folder = _copy(tmp_path / "synthesized", a, b)
    (folder / f"{a}.npz").rename(folder / "tmp.npz")
    (folder / f"{b}.npz").rename(folder / f"{a}.npz")
    (folder / "tmp.npz").rename(folder / f"{b}.npz")
    for name in (a, b):
        with pytest.raises(ControllerError) as err:
            load_lti(folder / f"{name}.npz")
        message = str(err.value)
        assert f"{name}.npz" in message and f"{name}.json" in message and "\n" not in message
        assert "re-synthesize" in message and "python -m testbed stamp" in message
    monkeypatch.setattr(registry, "SYNTHESIZED_DIR", folder)  # the registered name, too
    with pytest.raises(ControllerError, match="is not the design its sidecar"):
        make_controller(a)
    assert main(["run", "--scenario", "paper", "--set", "duration=0.05", "--controller", b]) == 2
    err_line = capsys.readouterr().err.strip()
    assert err_line.count("\n") == 0 and "is not the design its sidecar" in err_line


def test_designs_swapped_in_pairs_are_refused_by_name(tmp_path: Path, monkeypatch) -> None:
    folder = _copy(tmp_path / "synthesized", "mu", "hinf")
    for suffix in (".npz", ".json", ".plant.npz"):
        (folder / f"mu{suffix}").rename(folder / f"x{suffix}")
        (folder / f"hinf{suffix}").rename(folder / f"mu{suffix}")
        (folder / f"x{suffix}").rename(folder / f"hinf{suffix}")
    monkeypatch.setattr(registry, "SYNTHESIZED_DIR", folder)
    for name, holds in (("mu", "hinf"), ("hinf", "mu"), ("mu_cbf", "hinf")):
        with pytest.raises(ControllerError, match=f"holds the design named '{holds}'"):
            make_controller(name)


def test_an_edited_npz_or_plant_is_refused(tmp_path: Path) -> None:
    folder = _copy(tmp_path, "mu", "hinf")
    arrays = dict(np.load(folder / "mu.npz"))
    arrays["D"] = arrays["D"] * (1 + 1e-12)  # a tiny, valid change: only the hash sees it
    np.savez(folder / "mu.npz", **arrays)
    with pytest.raises(ControllerError, match="mu.npz is not the design"):
        load_lti(folder / "mu.npz")
    shutil.copy(folder / "hinf.plant.npz", folder / "hinf2.plant.npz")
    shutil.copy(SYNTHESIZED_DIR / "mu.plant.npz", folder / "hinf.plant.npz")  # foreign plant
    load_lti(folder / "hinf.npz")  # the controller never reads its plant
    with pytest.raises(Exception, match="hinf.plant.npz is not the plant"):
        load_analysis(folder, "hinf")
    (folder / "hinf.plant.npz").unlink()
    with pytest.raises(Exception, match="does not exist"):
        load_analysis(folder, "hinf")


def test_a_copied_pair_loads_without_its_plant(tmp_path: Path) -> None:
    for suffix in (".npz", ".json"):
        shutil.copy(SYNTHESIZED_DIR / f"dsa_mu{suffix}", tmp_path / f"mine{suffix}")
    assert _same(load_lti(tmp_path / "mine.npz"), load_lti(SYNTHESIZED_DIR / "dsa_mu.npz"))


def test_an_unstamped_sidecar_is_refused_with_how_to_stamp_it(tmp_path: Path, capsys) -> None:
    folder = _copy(tmp_path, "dsa_mu")
    side = folder / "dsa_mu.json"
    meta = json.loads(side.read_text())
    del meta[INTEGRITY]
    side.write_text(json.dumps(meta, indent=2))
    with pytest.raises(ControllerError) as err:
        load_lti(side)
    assert "records no sha256" in str(err.value)
    assert f"python -m testbed stamp {side}" in str(err.value)
    assert main(["stamp", "--check", str(folder)]) == 1
    assert main(["stamp", str(side)]) == 0
    assert "stamped:" in capsys.readouterr().out
    assert _same(load_lti(side, plant=True), load_lti(SYNTHESIZED_DIR / "dsa_mu.npz"))


def test_the_save_path_stamps_new_designs(tmp_path: Path) -> None:
    spec = load_lti(SYNTHESIZED_DIR / "dsa_mu.npz")
    npz, side = spec.save(tmp_path / "new")
    stamp = json.loads(side.read_text())[INTEGRITY]
    assert stamp["plant_npz_sha256"] is None and len(stamp["npz_sha256"]) == 64
    assert _same(load_lti(npz), spec)
    shutil.copy(SYNTHESIZED_DIR / "dsa_mu.plant.npz", tmp_path / "new.plant.npz")
    npz, side = spec.save(tmp_path / "new", plant=True)  # as save_design does
    assert json.loads(side.read_text())[INTEGRITY]["plant_npz_sha256"] is not None
    load_lti(npz, plant=True)


def test_an_edit_of_a_stamped_sidecar_is_refused(tmp_path: Path) -> None:
    """``"feedforward": null`` is a valid value, but not the one stamped: refused."""
    folder = _copy(tmp_path, "dsa_mu")
    side = folder / "dsa_mu.json"
    for key, value in (("feedforward", None), ("input_params",
                                               {"safety_signal": {"activation_m": 0.02}})):
        meta = json.loads((SYNTHESIZED_DIR / "dsa_mu.json").read_text())
        meta[key] = value
        side.write_text(json.dumps(meta, indent=2))
        with pytest.raises(ControllerError, match="changed after it was stamped"):
            load_lti(side)


_NAN, _INF = float("nan"), float("inf")
#: (field, bad value, words the refusal names), on a copy of ``dsa_mu.json``.
BAD_FIELDS = [
    *[("input_params", {"safety_signal": {"activation_m": v}}, "activation_m")
      for v in (-1, 0, 0.0, _NAN, _INF, -_INF, 10.0, "0.03", True, None, [0.03])],
    ("input_params", {"safety_signal": 0.03}, "input_params"),
    ("input_params", {"safety_signal": {}}, "activation_m"),
    ("input_params", {"safety_signal": {"activation_m": 0.03, "gain": 2}}, "unknown parameters"),
    ("input_params", {"telepathy": {"x": 1}}, "unknown group"),
    ("input_params", [], "input_params"), ("input_params", None, "input_params"),
    *[("dt", v, "dt") for v in (0, -1e-3, _NAN, _INF, "0.001", True, None, [1e-3])],
    *[("feedforward", v, "feedforward") for v in ("", 3, ["reference_velocity"])],
    ("feedforward", "telepathy", "unknown measurement group"),
    *[("name", v, "name") for v in ("", " ", 3, None)],
    *[("command_level", v, "command_level") for v in ("position", None, 1)],
    *[("inputs", v, "inputs") for v in ("tracking_error", [1], None)],
    ("inputs", ["tracking_error", "telepathy"], "unknown measurement"),
    ("input_units", ["rad"], "input_units"), ("input_units", "rad", "input_units"),
    ("output_units", ["N m"] * 3, "output_units"),
    *[("plant_hash", v, "plant_hash") for v in (3, "md5:abc", "sha256:xyz")],
    *[("regime", v, "regime") for v in ("", 3, None, "a/b")],
    ("synthesis", [], "synthesis"),
    *[("schema_version", v, "schema_version") for v in (2, "1", None)],
    ("extra_key", 1, "unknown sidecar keys"),
    *[(INTEGRITY, v, "stamp") for v in ({}, "x", [], {"npz_sha256": "zz"})],
    (INTEGRITY, None, "records no sha256"),
]


@pytest.mark.parametrize("key, value, words", BAD_FIELDS,
                         ids=[f"{k}={v!r}" for k, v, _ in BAD_FIELDS])
def test_every_sidecar_field_is_checked(tmp_path: Path, key: str, value, words: str) -> None:
    folder = _copy(tmp_path, "dsa_mu")
    side = folder / "dsa_mu.json"
    meta = json.loads(side.read_text())
    meta[key] = value
    side.write_text(json.dumps(meta, indent=2))
    with pytest.raises(ControllerError, match=words) as err:
        load_lti(side)
    assert "\n" not in str(err.value)
    if key != INTEGRITY:  # an invalid design is never stamped either
        with pytest.raises(ControllerError, match=words):
            stamp_sidecar(side)


def test_random_bit_flips_of_a_sidecar_never_load_other_numbers(tmp_path: Path) -> None:
    rng = np.random.default_rng(24)
    refused = same = 0
    for name in ("mu", "dsa_mu"):
        folder = _copy(tmp_path / name, name)
        side, original = folder / f"{name}.json", (folder / f"{name}.json").read_bytes()
        reference = load_lti(folder / f"{name}.npz")
        for bit in rng.choice(len(original) * 8, size=300, replace=False):
            flipped = bytearray(original)
            flipped[bit // 8] ^= 1 << (bit % 8)
            side.write_bytes(bytes(flipped))
            try:
                spec = load_lti(side)
            except ControllerError:
                refused += 1
                continue
            assert _same(spec, reference), f"bit {bit} of {name}.json loaded other numbers"
            same += 1
    print(f"600 flips: {refused} refused, {same} loaded the identical design")
    assert refused >= 590


def test_the_knob_rule() -> None:
    assert check_margin(0.02, "h_act") == 0.02 and check_margin(0, "d_m") == 0.0
    for value, knob in ((0, "h_act"), (-1e-9, "d_m"), (_NAN, None), (_INF, "m"),
                        (MAX_MARGIN_M * 1.01, "d_m"), (True, "d_m"), ("0.02", None)):
        with pytest.raises(ControllerError, match="must be a finite number"):
            check_margin(value, knob)


DSA_TOML = ('command_level = "velocity"\ninputs = ["tracking_error", "safety_signal"]\n'
            'feedforward = "reference_velocity"\n')


@pytest.mark.parametrize("extra, words", [
    ("[input_params.safety_signal]\nactivation_m = -5\n", "activation_m"),
    ("[input_params.safety_signal]\nactivation_m = nan\n", "activation_m"),
    ("[input_params.safety_signal]\nactivation_m = inf\n", "activation_m"),
    ("[input_params.safety_signal]\nactivation_m = 0\n", "activation_m"),
    ("[input_params.safety_signal]\nactivation_m = 3.0\n", "activation_m"),
    ("[input_params.safety_signal]\nactivation_m = \"0.03\"\n", "table of numbers"),
    ("[input_params.safety_signal]\nactivation_m = true\n", "table of numbers"),
    ("[input_params.safety_signal]\nactivation = 0.03\n", "unknown parameters"),
    ("[input_params.telepathy]\nx = 1\n", "unknown group"),
    ("dt = nan\n[input_params.safety_signal]\nactivation_m = 0.03\n", "dt"),
    ("dt = -0.001\n[input_params.safety_signal]\nactivation_m = 0.03\n", "dt"),
    ("name = \"\"\n[input_params.safety_signal]\nactivation_m = 0.03\n", "name"),
    ("regime = \"\"\n[input_params.safety_signal]\nactivation_m = 0.03\n", "regime"),
    ("", "needs input_params"),
], ids=lambda v: v.replace("\n", " ").strip()[:40] if isinstance(v, str) else v)
def test_toml_sidecars_follow_the_same_rules(tmp_path: Path, extra: str, words: str) -> None:
    spec = load_lti(SYNTHESIZED_DIR / "dsa_mu.npz")
    path = tmp_path / "K.mat"
    scipy.io.savemat(path, {"A": spec.A, "B": spec.B, "C": spec.C, "D": spec.D, "Ts": spec.dt})
    toml = DSA_TOML.replace("feedforward", "name = \"ok\"\nfeedforward") \
        if "name" not in extra else DSA_TOML
    path.with_suffix(".toml").write_text(toml + extra)
    with pytest.raises(ControllerError, match=words) as err:
        load_mat(path)
    assert "\n" not in str(err.value)


def test_a_valid_toml_sidecar_loads_the_knob_it_states(tmp_path: Path) -> None:
    spec = load_lti(SYNTHESIZED_DIR / "dsa_mu.npz")
    path = tmp_path / "K.mat"
    scipy.io.savemat(path, {"A": spec.A, "B": spec.B, "C": spec.C, "D": spec.D, "Ts": spec.dt})
    path.with_suffix(".toml").write_text(
        DSA_TOML + "[input_params.safety_signal]\nactivation_m = 0.025\n")
    loaded = load_mat(path)
    assert math.isclose(loaded.input_params["safety_signal"]["activation_m"], 0.025)
    assert np.array_equal(loaded.A, spec.A)
