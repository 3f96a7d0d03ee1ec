"""The runnable services by name (what ``wander run <service>`` starts)."""

from __future__ import annotations

from importlib import import_module

SERVICES: dict[str, str] = {
    "router": "wander.bus.router:RouterNode",
    "sensor_bridge": "wander.sensor_bridge.node:SensorBridgeNode",
    "admittance": "wander.admittance.node:AdmittanceNode",
    "base_bridge": "wander.base_bridge.node:BaseBridgeNode",
    "optimizer": "wander.optimizer.node:OptimizerNode",
    "fake_ros2_base": "wander.evaluation.devices.fake_ros2_base:FakeRos2BaseNode",
    "recorder": "wander.recorder.node:RecorderNode",
    "foxglove": "wander.foxglove.node:FoxgloveBridgeNode",
    "simulated_subject": "wander.evaluation.subject.node:SimulatedSubjectNode",
    "console": "wander.consoles.web.node:ConsoleNode",
}


def service_class(name: str):
    module, _, attr = SERVICES[name].partition(":")
    return getattr(import_module(module), attr)
