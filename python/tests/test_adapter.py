"""uvo.adapter_info reports what `uvo info --json` reports."""

import json

import uvo


def test_adapter_info_equals_the_cli(uvo_cli):
    cli = json.loads(uvo_cli("info", "--json"))
    got = uvo.adapter_info()
    assert got == cli
    assert got["name"] and got["limits"]["maxStorageBuffersPerShaderStage"] > 0


def test_an_adapter_is_picked_by_part_of_its_name():
    name = uvo.adapter_info()["name"]
    assert uvo.adapter_info(adapter=name[:4].upper())["name"] == name
