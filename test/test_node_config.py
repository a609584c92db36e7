"""The shipped parameter files: generated from the declarations, loadable as they are."""

from pathlib import Path

import pytest
from rclpy.parameter import parameter_dict_from_yaml_file, parameter_value_to_python

from pma_epsmc.nodes import defaults
from pma_epsmc.nodes.controller_node import ControllerNode
from pma_epsmc.nodes.reference_node import ReferenceNode
from pma_epsmc.nodes.sim_node import SimNode
from pma_epsmc.params import files as paramfile
from pma_epsmc.params import nodes as node_params
from pma_epsmc.params import shipped as config
from pma_epsmc.params.values import ros_values

DOMAIN = 16
ROOT = Path(__file__).resolve().parents[1]
NODES = {"controller": ControllerNode, "sim": SimNode, "reference": ReferenceNode}


def declared(node):
    """Return ``{parameter: default}`` as ``node`` declares them (no file involved)."""
    return {k: v for prefix, obj in defaults.node_groups(node)
            for k, v in ros_values(prefix, obj).items()}


@pytest.mark.parametrize("node", defaults.FILES)
def test_committed_file_equals_the_generated_one(node):
    assert (ROOT / defaults.FILES[node]).read_text(encoding="utf-8") == defaults.render(node)


@pytest.mark.parametrize("node", defaults.FILES)
def test_file_parses_with_rclpy_to_the_declared_defaults_and_types(node):
    path = str(ROOT / defaults.FILES[node])
    params = parameter_dict_from_yaml_file(path)  # the single node entry's parameters
    values = {k: parameter_value_to_python(v.value) for k, v in params.items()}
    expected = declared(node)
    assert values == expected
    assert {k: type(v) for k, v in values.items()} == {k: type(v) for k, v in expected.items()}


@pytest.mark.parametrize("node", defaults.FILES)
def test_node_started_with_the_file_has_the_declared_defaults(module_graph, node):
    path = str(ROOT / defaults.FILES[node])
    started = module_graph.start(NODES[node], namespace=f"/{node}_file",
                                 args=["--ros-args", "--params-file", path])
    expected = declared(node)
    got = module_graph.get_params(started.get_fully_qualified_name(), *expected)
    assert got == expected


def test_check_mode_reports_a_stale_file(tmp_path):
    (tmp_path / "config").mkdir()
    assert defaults.main([str(tmp_path)]) == 0
    assert defaults.main(["--check", str(tmp_path)]) == 0
    (tmp_path / defaults.FILES["sim"]).write_text("/**/sim: {ros__parameters: {}}\n")
    assert defaults.main(["--check", str(tmp_path)]) == 1


@pytest.fixture
def no_shipped_model(monkeypatch):
    """Look up shipped files as an install without the identified model would."""
    real = paramfile.share_file
    monkeypatch.setattr(paramfile, "share_file",
                        lambda relative: None if relative == config.MODEL_FILE else real(relative))


def test_missing_shipped_model_is_an_error_for_the_core(no_shipped_model):
    with pytest.raises(FileNotFoundError, match=config.MODEL_FILE):
        config.load_model()


def test_missing_shipped_model_is_an_error_for_the_controller_node(no_shipped_model):
    # not a fallback to PmaModel() defaults: EPSMC would run on an unidentified model
    with pytest.raises(FileNotFoundError, match=config.MODEL_FILE):
        node_params.load_model("")
