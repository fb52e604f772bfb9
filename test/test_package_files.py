"""The package's install files agree: launch XML, console scripts, parameter files, package.xml."""
import ast
import importlib
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import yaml

from cyclist_state_ros.graph import NODE_NAMES, OPTIONAL_NODE_NAMES

ROOT = Path(__file__).resolve().parents[1]
NODES = NODE_NAMES + OPTIONAL_NODE_NAMES


def console_scripts() -> dict[str, str]:
    tree = ast.parse((ROOT / 'setup.py').read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Dict):
            keys = [k.value for k in node.keys if isinstance(k, ast.Constant)]
            if 'console_scripts' in keys:
                entries = node.values[keys.index('console_scripts')]
                return dict(tuple(s.strip() for s in e.value.split('=')) for e in entries.elts)
    raise AssertionError('setup.py has no console_scripts')


def test_launch_file_names_existing_executables_and_parameter_files():
    scripts = console_scripts()
    launch = ET.parse(ROOT / 'launch' / 'cyclist_state.launch.xml').getroot()
    nodes = launch.findall('node')
    assert sorted(n.get('exec') for n in nodes) == sorted(NODES)
    for node in nodes:
        assert node.get('pkg') == 'cyclist_state_ros'
        module, func = scripts[node.get('exec')].split(':')
        assert callable(getattr(importlib.import_module(module), func))
        for param in node.findall('param'):
            ref = param.get('from')
            if ref and 'find-pkg-share' in ref:
                rel = re.sub(r'^\$\(find-pkg-share cyclist_state_ros\)/', '', ref)
                assert (ROOT / rel).is_file(), rel
    arg_default = launch.find("arg[@name='params_file']").get('default')
    assert (ROOT / arg_default.split(')/')[1]).is_file()
    profile = launch.find('set_env').get('value').split(')/')[1]
    assert (ROOT / profile).is_file()


def test_every_node_has_a_parameter_file_in_ros_format():
    for name in NODES:
        data = yaml.safe_load((ROOT / 'config' / f'{name}.param.yaml').read_text())
        assert list(data) == ['/**'] and 'ros__parameters' in data['/**'], name
        assert data['/**']['ros__parameters'], f'{name}: no parameters'


def test_package_xml_is_format_3_ament_python():
    pkg = ET.parse(ROOT / 'package.xml').getroot()
    assert pkg.get('format') == '3' and pkg.findtext('name') == 'cyclist_state_ros'
    assert pkg.find('export/build_type').text == 'ament_python'
    assert (ROOT / 'resource' / 'cyclist_state_ros').is_file()
    msgs = ET.parse(ROOT / 'msg_defs' / 'package.xml').getroot()
    assert msgs.findtext('name') == 'cyclist_state_msgs'
    assert msgs.findtext('member_of_group') == 'rosidl_interface_packages'
    declared = re.findall(r'"msg/(\w+)\.msg"', (ROOT / 'msg_defs' / 'CMakeLists.txt').read_text())
    assert sorted(declared) == sorted(p.stem for p in (ROOT / 'msg_defs' / 'msg').glob('*.msg'))
