"""thruster_biped.train.policy_spec: the shorthand parsed into a typed spec in one place, the
registry of named baselines that the benchmark, the sweep, the report and the main job read, spec
files in YAML and JSON, and clear errors for names and specs that name no policy."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

import thruster_biped
from thruster_biped.train import benchmark, report, study
from thruster_biped.train.policy_spec import (
    BASELINES,
    PAIR_NMPC,
    PAIR_REFERENCE,
    PLAIN_BASELINES,
    PolicySpec,
    PolicySpecError,
    dump_policy_file,
    load_policy_file,
    parse_policy,
    shorthand,
)
from thruster_biped.train.sweep import grid

ROOT = Path(__file__).resolve().parents[2]


def test_the_shorthand_parses_into_kind_options_and_env_keywords() -> None:
    spec = parse_policy("nmpc-full-impact:thrusters=pair,thrust_phases=gait,single_support=guard,design_push=0.06")
    assert spec.kind == "nmpc"
    assert dict(spec.options) == {"horizon": "impact", "single_support": "guard", "design_push": 0.06}
    assert dict(spec.env_kwargs) == {"action_mode": "full", "thrusters": "pair", "thrust_phases": "gait"}
    assert spec.name == "nmpc-full-impact:thrusters=pair,thrust_phases=gait,single_support=guard,design_push=0.06"
    assert spec.short_name == "nmpc-full-impact:pair,gait,guard,0.06"
    assert spec.channels == "full" and spec.label == spec.name
    reference = parse_policy("default:thrusters=pair,single_support=guard")
    assert (reference.kind, dict(reference.options)) == ("default", {})
    assert dict(reference.env_kwargs) == {"action_mode": "thrust", "thrusters": "pair",
                                          "residual": thruster_biped.Residual(single_support="guard").as_dict()}
    assert reference.channels == "any"
    learned = parse_policy("runs/gait/seed3/final_model.zip")
    assert learned.kind == "learned" and learned.path == Path("runs/gait/seed3/final_model.zip")
    assert learned.short_name == "gait/seed3" and learned.short_label == "learned (PPO)" and learned.channels is None
    # A spec is frozen, options and env keywords included.
    with pytest.raises(AttributeError):
        spec.kind = "zero"  # type: ignore[misc]
    with pytest.raises(TypeError):
        spec.options["horizon"] = "window"  # type: ignore[index]


def test_the_registry_names_every_baseline_once_with_its_labels() -> None:
    assert set(PLAIN_BASELINES) == {"nmpc", "nmpc-full", "nmpc-impact", "nmpc-full-impact", "default", "zero"}
    for name, spec in BASELINES.items():
        assert spec.name == name and parse_policy(name) is spec
        assert shorthand(spec) == name  # the registry's names are the shorthand's
        assert report.label(name) == spec.label != name
        assert spec.short_label and len(spec.short_label) <= 30
    assert report.label("nmpc-full") == "NMPC, window only (the paper's baseline)"
    assert report.label(PAIR_REFERENCE.name) == "the policy's reference alone (default law + stance guard)"
    assert report.label("nmpc-full:thrusters=pair") == "nmpc-full:thrusters=pair"  # unregistered: its name
    # The main job's and the complete study's baselines are the registry's.
    settings = study.Settings()
    assert {*settings.paper_baselines, *settings.robust_baselines, *study.SMOKE.paper_baselines} <= set(BASELINES)
    assert settings.robust_baselines == (PAIR_NMPC.name, PAIR_REFERENCE.name)
    reproduce = (ROOT / "scripts" / "reproduce.sh").read_text()
    pair = re.search(r'pair_gait="([^"]+)"', reproduce).group(1)
    for used in re.findall(r'"(nmpc[\w-]*|default):\$pair_gait([^"]*)"', reproduce):
        assert f"{used[0]}:{pair}{used[1]}" in BASELINES
    # The sweep takes the plain baselines, each compared with the configurations of its channels.
    assert grid.BASELINES == {"nmpc": "thrust", "nmpc-full": "full", "nmpc-impact": "thrust", "nmpc-full-impact": "full",
                              "default": "any", "zero": "any"}


@pytest.mark.parametrize("suffix", [".yaml", ".json"])
def test_spec_files_round_trip_and_take_the_shorthand(tmp_path: Path, suffix: str) -> None:
    specs = [BASELINES["nmpc-full"], PAIR_REFERENCE, parse_policy("runs/x/final_model.zip"),
             PolicySpec("nmpc", {"horizon": "impact", "model": "true"}, {"action_mode": "full"}, name="nmpc-true-model",
                        label="NMPC on the true model")]
    path = dump_policy_file(specs, tmp_path / f"policies{suffix}")
    assert load_policy_file(path) == specs
    assert [PolicySpec.from_dict(s.to_dict()) for s in specs] == specs
    if suffix == ".json":
        assert json.loads(path.read_text())["policies"][0]["kind"] == "nmpc"
    handwritten = tmp_path / f"hand{suffix}"
    data = [{"kind": "nmpc", "options": {"horizon": "window", "single_support": "off"},
             "env_kwargs": {"action_mode": "full", "thrusters": "pair"}}, "zero"]
    handwritten.write_text(json.dumps(data))  # JSON is YAML too
    loaded = load_policy_file(handwritten)
    # A spec the shorthand can say is named by it, so results name it as the command line would.
    assert loaded[0].name == "nmpc-full:thrusters=pair,single_support=off"
    assert loaded[0] == parse_policy("nmpc-full:thrusters=pair,single_support=off")
    assert loaded[1] is BASELINES["zero"]


def test_names_and_specs_that_name_no_policy_raise_a_clear_error(tmp_path: Path) -> None:
    assert issubclass(PolicySpecError, thruster_biped.InvalidParameterError)
    assert issubclass(PolicySpecError, ValueError)
    for bad in ["default:single_support=on", "default:design_push=0.04", "zero:single_support=guard", "nmpc:thruster=pair",
                "nmpc:thrusters", "nmpcc:thrusters=pair", "nmpc:design_push=big", "zero:design_push=0.1",
                "nmpc:friction_backoff=big", "default:friction_backoff=0.2"]:
        with pytest.raises(PolicySpecError, match="baseline"):
            parse_policy(bad)
    with pytest.raises(PolicySpecError, match="a policy is a baseline name or an SB3 .zip"):
        parse_policy("")
    with pytest.raises(PolicySpecError, match="unknown policy kind 'mpc'"):
        PolicySpec.from_dict({"kind": "mpc"})
    with pytest.raises(PolicySpecError, match=r"unknown option\(s\) \['horizn'\] of a 'nmpc' policy"):
        PolicySpec("nmpc", {"horizn": "impact"})
    with pytest.raises(PolicySpecError, match="unknown option"):
        PolicySpec("zero", {"horizon": "impact"})
    with pytest.raises(PolicySpecError, match="has the keys"):
        PolicySpec.from_dict({"kind": "zero", "env": {"thrusters": "pair"}})
    with pytest.raises(PolicySpecError, match="bad options"):
        parse_policy("nmpc:single_support=off,design_push=0.04")  # the guard's impulse without the guard
    with pytest.raises(PolicySpecError, match="bad options"):
        PolicySpec("nmpc", {"horizon": "forever"})
    with pytest.raises(PolicySpecError, match="give it a name"):
        PolicySpec("nmpc", {"model": "true"})
    with pytest.raises(PolicySpecError, match="options name its checkpoint"):
        PolicySpec("learned")
    broken = tmp_path / "broken.yaml"
    broken.write_text("policies: [kind: nmpc\n")
    with pytest.raises(PolicySpecError, match="not valid YAML"):
        load_policy_file(broken)
    (tmp_path / "empty.json").write_text("[]")
    with pytest.raises(PolicySpecError, match="no policies"):
        load_policy_file(tmp_path / "empty.json")
    with pytest.raises(PolicySpecError, match="cannot read"):
        load_policy_file(tmp_path / "missing.yaml")
    # The benchmark's command line says so and exits.
    with pytest.raises(SystemExit) as e:
        benchmark.main(["--policies", "nmpcc", "--out", str(tmp_path / "b")])
    assert e.value.code == 2


def test_the_benchmark_runs_the_specs_of_a_file_under_their_names(tmp_path: Path) -> None:
    specs = tmp_path / "policies.yaml"
    specs.write_text("policies:\n"
                     "  - kind: default\n"
                     "    env_kwargs: {action_mode: thrust, thrusters: pair}\n"
                     "    name: pair-default-law\n"
                     "  - zero\n")
    results = benchmark.main(["--policies", "default", "--policy-file", str(specs), "--seeds", "2", "--gait-steps", "2",
                              "--out", str(tmp_path / "out")])
    assert [r.policy for r in results] == ["default", "pair-default-law", "zero"]
    rows = json.loads((tmp_path / "out" / "results.json").read_text())
    assert [r["policy"] for r in rows] == ["default", "pair-default-law", "zero"]
    same = benchmark.evaluate("default:thrusters=pair", seeds=2, gait_steps=2)
    assert rows[1]["episode_success"] == same.episode_success and rows[1]["speed"] == pytest.approx(same.speed)
