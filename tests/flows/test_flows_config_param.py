"""The flow boundary (flows/reconstruct.py, flows/watch.py): the config crosses as a RigorConfig, the same
object in process; JSON mappings (deployments, manifests) are validated into one before the run starts."""
from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from rigor.config import RigorConfig, load_config, preset_config

REPO = Path(__file__).resolve().parents[2]


def _schema(entrypoint: str) -> dict:
    from prefect.utilities.callables import parameter_schema

    from flows.reconstruct import reconstruct_sequence
    from flows.watch import watch_drop_folder

    flows = {"flows/reconstruct.py:reconstruct_sequence": reconstruct_sequence,
             "flows/watch.py:watch_drop_folder": watch_drop_folder}
    return parameter_schema(flows[entrypoint]).model_dump()


def test_deployment_parameters_and_full_configs_fit_the_flow_schema():
    """What `prefect deploy` registers (the schema derived from RigorConfig) accepts deploy/prefect.yaml's
    JSON parameters and a full config dump, and refuses an unknown field before any run starts."""
    from prefect.utilities.schema_tools.validation import validate

    deployments = yaml.safe_load((REPO / "deploy" / "prefect.yaml").read_text())["deployments"]
    checked = 0
    for dep in deployments:
        if "config" in dep["parameters"]:
            assert not validate(dep["parameters"], _schema(dep["entrypoint"])), dep["name"]
            checked += 1
    assert checked == 3
    schema = _schema("flows/reconstruct.py:reconstruct_sequence")
    full = load_config("fast", None, {"predictor.simulated.noise": "gentle"}).model_dump(mode="json")
    assert not validate({"capture": "c", "out": "o", "config": full}, schema)
    assert validate({"capture": "c", "out": "o", "config": {"verify": {"scale_maxx": 1.3}}}, schema)


@pytest.mark.slow  # starts the session's Prefect test server (~15 s on 2 shared cores)
def test_the_flow_receives_the_config_object_or_a_validated_mapping(prefect_harness, monkeypatch, tmp_path):
    from prefect.exceptions import ParameterTypeError

    import flows.reconstruct as fr

    seen: list = []
    monkeypatch.setattr(fr, "prepare_run", lambda capture, out, cfg, store, force: seen.append(cfg) or "ctx")
    monkeypatch.setattr(fr, "run_recipe", lambda ctx, launch, plan=None: {"summary": {}})
    cfg = load_config("fast", None, {"predictor.simulated.noise": "gentle"})
    fr.reconstruct_sequence("cap", str(tmp_path), cfg)
    assert seen[-1] is cfg  # no dict round trip
    fr.reconstruct_sequence("cap", str(tmp_path), cfg.model_dump(mode="json"))
    assert isinstance(seen[-1], RigorConfig) and seen[-1] == cfg
    fr.reconstruct_sequence("cap", str(tmp_path), {})
    assert seen[-1] == RigorConfig()  # a deployment's `config: {}` = the defaults, as before
    fr.reconstruct_sequence("cap", str(tmp_path), preset="fast")
    assert seen[-1] is preset_config("fast")
    with pytest.raises(ParameterTypeError, match=r"config\.verify: scale_min \(2\.0\) must be <= scale_max"):
        fr.reconstruct_sequence("cap", str(tmp_path), {"verify": {"scale_min": 2.0}})
    assert len(seen) == 4
