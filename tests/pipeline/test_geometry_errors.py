"""The geometry's input errors about terminals, worded in the scenario's terms."""

from __future__ import annotations

from types import SimpleNamespace

import pytest

from mctp.errors import InputError
from mctp.geometry.legs import flight_data
from mctp.geometry.legs.site import UnreachableError, UnservableError, unreachable
from mctp.pipeline.geometry import scenario_worded


class _Named:
    source = "my/scenario.toml"


def test_an_unreachable_terminal_names_the_scenario_file():
    with pytest.raises(InputError) as caught, scenario_worded(_Named()):
        raise unreachable("s1", "i7")
    assert str(caught.value) == ("my/scenario.toml: no collision-free route from 's1' to 'i7' "
                                 "on the control network (is one of them boxed in?)")
    assert not isinstance(caught.value, UnreachableError)


def test_an_unservable_task_names_its_entry():
    with pytest.raises(InputError) as caught, scenario_worded(_Named()):
        raise UnservableError(3, "i4", "no drone can serve it within endurance_s = 40 s")
    assert str(caught.value) == ("my/scenario.toml: tasks[3] (id 'i4'): no drone can serve it "
                                 "within endurance_s = 40 s")


def test_a_disconnected_network_is_an_unreachable_terminal(monkeypatch):
    monkeypatch.setattr(flight_data.near, "disconnected_pair", lambda network: (0, 1))
    with pytest.raises(UnreachableError) as caught:
        flight_data._check_connected(SimpleNamespace(terminal_ids=("a", "b")))
    assert str(caught.value) == str(unreachable("a", "b"))
