"""The live view's server callbacks: clients' subscriptions and parameter requests.

They run in the foxglove server's threads and hand over to the `LiveView` (live_view.py):
a subscription is counted, a parameter request goes to the rig's parameter services
(`rig_parameters.RigParameters`), and no exception goes back into the server's thread.
"""

from __future__ import annotations

from typing import Any

from foxglove import Parameter, StatusLevel
from foxglove.websocket import ServerListener


class ViewListener(ServerListener):
    """The server's callbacks (they run in the server's threads): hand over to the view."""

    def __init__(self, view: Any) -> None:
        """view: the `LiveView` (its client_subscribed, rig_params, status, server)."""
        self.view = view

    def on_subscribe(self, client: Any, channel: Any) -> None:
        self.view.client_subscribed(channel.topic, +1)

    def on_unsubscribe(self, client: Any, channel: Any) -> None:
        self.view.client_subscribed(channel.topic, -1)

    def on_get_parameters(self, client: Any, param_names: list[str],
                          request_id: str | None = None) -> list[Parameter]:
        if self.view.rig_params is None:
            return []
        try:
            return self.view.rig_params.get(param_names)
        except Exception as err:  # noqa: BLE001 (never into the server's thread)
            self.view.status(f'getting parameters failed: {err}', StatusLevel.Error)
            return []

    def on_set_parameters(self, client: Any, parameters: list[Parameter],
                          request_id: str | None = None) -> list[Parameter]:
        names = [p.name for p in parameters]
        if self.view.rig_params is None:
            return []
        try:
            for p in parameters:
                error = self.view.rig_params.set(p.name, p.get_value())
                if error:
                    self.view.status(error, StatusLevel.Error)
            values = self.view.rig_params.get(names)  # what the nodes hold now
        except Exception as err:  # noqa: BLE001
            self.view.status(f'setting parameters failed: {err}', StatusLevel.Error)
            return []
        self.view.server.publish_parameter_values(values)
        return values
