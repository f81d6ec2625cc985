"""The topology is stated once (twin/contract/topology.py): docs/interfaces.md, the services, the
ACL and the kit must say what it says."""

from __future__ import annotations

import re

import pytest

from tests.support.paths import ROOT
from twin.commands import secure
from twin.contract import msgs, topology
from twin.services.disturbance import Disturbance
from twin.services.planner import Planner
from twin.services.uav import Uav
from twin.services.winch import Winch

ROUTES = {r.key: r for r in topology.ROUTES}


def readme_key_table() -> dict[str, tuple[str, str, set[str]]]:
    """docs/interfaces.md's "Keys and messages" table: key -> (message, publisher, readers)."""
    text = (ROOT / "docs" / "interfaces.md").read_text()
    section = text[text.index("## Keys and messages") :]
    table = section[section.index("| key |") :].split("\n\n")[0].splitlines()[2:]
    rows = {}
    for line in table:
        key, message, _rate, publisher, readers = (c.strip() for c in line.strip("|").split("|"))
        key = key.replace("liveliness ", "").strip("`")
        # "(recorder)" reads everything; "(drag on the tether)" and the like say why.
        names = {n.strip() for n in re.sub(r"\([^)]*\)", "", readers).split(",")} - {""}
        rows[key] = (message.split("`")[1] if "`" in message else message, publisher, names)
    return rows


def test_the_readme_key_table_is_the_topology() -> None:
    rows = readme_key_table()
    assert rows.pop("alive/<service>")[1:] == (topology.EACH_SERVICE, {topology.SUPERVISOR})
    assert set(rows) == set(ROUTES)
    for key, (message, publisher, readers) in rows.items():
        route = ROUTES[key]
        assert (message, publisher, readers) == (
            route.message,
            route.publisher,
            set(route.readers),
        ), key


def test_every_key_has_its_message_type() -> None:
    assert {k: cls.__name__ for k, cls in msgs.KEYS.items()} == topology.MESSAGES


@pytest.mark.parametrize("service", [Disturbance, Winch, Uav, Planner])
def test_each_service_declares_what_the_topology_says(service) -> None:
    assert set(service.inputs) == set(topology.READS[service.name])
    assert set(service.outputs) == set(topology.PROVIDES[service.name])


def _may_put(acl: dict, name: str, key: str) -> bool:
    rule = {r["id"]: r for r in acl["rules"]}[f"put-{name}"]
    return f"{secure.ROOT}/*/{key}" in rule["key_exprs"]


def test_the_acl_lets_each_publisher_put_its_keys_and_nobody_else() -> None:
    """Under --secure a forgotten ACL entry makes the router drop a key without a word."""
    acl = secure.acl_config()
    for route in topology.ROUTES:
        for name in secure.DEFAULT_SERVICES:
            key = route.key.replace("<service>", name)
            if route.publisher in (*topology.SERVICES, topology.SUPERVISOR):
                assert _may_put(acl, name, key) == (name == route.publisher), (name, key)
            elif name in topology.SERVICES:  # a group: every simulated service is in it
                assert _may_put(acl, name, key), (name, key)
    assert secure.allowed_puts("recorder") == ["health/recorder"]  # it only listens
