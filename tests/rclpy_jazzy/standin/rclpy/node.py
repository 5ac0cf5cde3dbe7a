"""rclpy.node.Node with Jazzy's signatures and parameter rules.

Checked as rclpy checks them: node and topic names, message types (generated classes only), QoS
(a QoSProfile or an int depth), declare_parameter's typing (the type comes from the default and an
override of another type is refused; an int is not a double), ParameterDescriptor instances,
timer periods; use_sim_time and start_type_description_service are declared by the node itself,
as rclpy's time source and type description service do.
"""

from __future__ import annotations

import math
import re
from typing import Any

from rclpy import _standin
from rclpy._rclpy_pybind11 import RCLError
from rclpy.callback_groups import CallbackGroup, MutuallyExclusiveCallbackGroup
from rclpy.clock import Clock, ROSClock
from rclpy.context import Context, get_default_context
from rclpy.exceptions import (
    InvalidNamespaceException,
    InvalidNodeNameException,
    InvalidParameterTypeException,
    InvalidParameterValueException,
    InvalidTopicNameException,
    NoTypeSupportImportedException,
    ParameterAlreadyDeclaredException,
    ParameterImmutableException,
    ParameterNotDeclaredException,
    ParameterUninitializedException,
)
from rclpy.logging import RcutilsLogger
from rclpy.parameter import Parameter
from rclpy.publisher import Publisher
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.subscription import Subscription
from rclpy.time import Time
from rclpy.timer import Rate, Timer

_NODE_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
_NAMESPACE = re.compile(r"/|(/[A-Za-z_][A-Za-z0-9_]*)+")
_TOPIC = re.compile(r"~?/?([A-Za-z_{][A-Za-z0-9_{}]*)(/[A-Za-z_{][A-Za-z0-9_{}]*)*|~")


def check_is_valid_msg_type(msg_type: Any) -> None:
    try:
        support = msg_type.__class__._TYPE_SUPPORT
    except AttributeError:
        raise AttributeError(f"{msg_type!r} is not a ROS 2 message type (no _TYPE_SUPPORT): "
                             "pass a generated message class") from None
    if support is None:
        msg_type.__class__.__import_type_support__()
        if msg_type.__class__._TYPE_SUPPORT is None:
            raise NoTypeSupportImportedException()


def _as_qos(qos_profile: Any) -> QoSProfile:
    if isinstance(qos_profile, QoSProfile):
        return qos_profile
    if isinstance(qos_profile, int) and not isinstance(qos_profile, bool):
        return QoSProfile(depth=qos_profile)
    raise TypeError(f"Expected QoSProfile or int, but received {type(qos_profile)!r}")


class Node:
    PARAM_REL_TOL = 1e-6

    def __init__(self, node_name: str, *, context: Context | None = None,
                 cli_args: list[str] | None = None, namespace: str | None = None,
                 use_global_arguments: bool = True, enable_rosout: bool = True,
                 start_parameter_services: bool = True,
                 parameter_overrides: list[Parameter] | None = None,
                 allow_undeclared_parameters: bool = False,
                 automatically_declare_parameters_from_overrides: bool = False,
                 enable_logger_service: bool = False) -> None:
        self._context = context or get_default_context()
        if not self._context.ok():
            raise RCLError("failed to create node: the given context is not valid, either "
                           "rcl_init() was not called or rcl_shutdown() was called")
        args: dict[str, Any] = {"remaps": [], "params": [], "params_files": []}
        if use_global_arguments:
            for key in args:
                args[key] = list(self._context.ros_args.get(key, []))
        if cli_args is not None:
            try:
                _, local = _standin.split_ros_args(["node", *cli_args])
            except _standin.RosArgsError as exc:
                raise RCLError(str(exc)) from None
            for key in args:
                args[key] += local[key]
        self._remaps = {}
        for src, dst in args["remaps"]:
            if src.startswith("__node") or src.startswith("__name"):
                node_name = dst
            elif src == "__ns":
                namespace = dst
            else:
                self._remaps[src] = dst
        if not isinstance(node_name, str) or not _NODE_NAME.fullmatch(node_name):
            raise InvalidNodeNameException(node_name)
        namespace = namespace or "/"
        if not namespace.startswith("/"):
            namespace = "/" + namespace
        if not _NAMESPACE.fullmatch(namespace):
            raise InvalidNamespaceException(namespace)
        self._name, self._namespace = node_name, namespace
        fq = self.get_fully_qualified_name()
        self._parameter_overrides: dict[str, Parameter] = {}
        for path in args["params_files"]:
            try:
                values = _standin.params_file_overrides(path, fq)
            except _standin.RosArgsError as exc:
                raise RCLError(str(exc)) from None
            for name, value in values.items():
                self._parameter_overrides[name] = Parameter(name, value=value)
        for name, value in args["params"]:
            self._parameter_overrides[name] = Parameter(name, value=value)
        for p in parameter_overrides or []:
            if not isinstance(p, Parameter):
                raise TypeError(f"parameter_overrides must hold rclpy Parameters, got {p!r}")
            self._parameter_overrides[p.name] = p
        self._allow_undeclared = allow_undeclared_parameters
        self._parameters: dict[str, Parameter] = {}
        self._descriptors: dict[str, Any] = {}
        self.declared: list[dict] = []  # for the report, in declaration order
        self._on_set: list = []
        self._publishers: list[Publisher] = []
        self._subscriptions: list[Subscription] = []
        self._timers: list[Timer] = []
        self._default_group = MutuallyExclusiveCallbackGroup()
        self._executor = None
        self._logger = RcutilsLogger(fq.lstrip("/").replace("/", "."))
        self._clock = ROSClock()
        self._destroyed = False
        if automatically_declare_parameters_from_overrides:
            for name, p in self._parameter_overrides.items():
                self.declare_parameter(name, p.value)
        # rclpy's TimeSource and TypeDescriptionService declare these on every node.
        if not self.has_parameter("use_sim_time"):
            self.declare_parameter("use_sim_time", False)
        self._apply_use_sim_time(self.get_parameter("use_sim_time").value)
        if not self.has_parameter("start_type_description_service"):
            self.declare_parameter("start_type_description_service", True)
        _standin.NODES.append(self)

    # names, clock, logger, executor
    def get_name(self) -> str:
        return self._name

    def get_namespace(self) -> str:
        return self._namespace

    def get_fully_qualified_name(self) -> str:
        return ("" if self._namespace == "/" else self._namespace) + "/" + self._name

    def get_clock(self) -> Clock:
        return self._clock

    def get_logger(self) -> RcutilsLogger:
        return self._logger

    @property
    def context(self) -> Context:
        return self._context

    @property
    def default_callback_group(self) -> CallbackGroup:
        return self._default_group

    @property
    def executor(self):
        return self._executor

    @executor.setter
    def executor(self, new_executor) -> None:
        if self._executor is not None and self._executor is not new_executor:
            self._executor.remove_node(self)
        self._executor = new_executor

    @property
    def publishers(self):
        return iter(self._publishers)

    @property
    def subscriptions(self):
        return iter(self._subscriptions)

    @property
    def timers(self):
        return iter(self._timers)

    # parameters
    def declare_parameter(self, name: str, value: Any = None, descriptor: Any = None,
                          ignore_override: bool = False) -> Parameter:
        if value is None and descriptor is None:
            return self.declare_parameters("", [(name,)], ignore_override)[0]
        from rcl_interfaces.msg import ParameterDescriptor

        descriptor = ParameterDescriptor() if descriptor is None else descriptor
        return self.declare_parameters("", [(name, value, descriptor)], ignore_override)[0]

    def declare_parameters(self, namespace: str, parameters: list[tuple],
                           ignore_override: bool = False) -> list[Parameter]:
        from rcl_interfaces.msg import ParameterDescriptor

        declared = []
        for index, entry in enumerate(parameters):
            if not isinstance(entry, tuple) or not 1 <= len(entry) <= 3:
                raise TypeError(f"Invalid parameter tuple at index {index}: {entry!r}")
            name = entry[0]
            if not isinstance(name, str):
                raise TypeError(f"First element {name} at index {index} in parameters list "
                                "is not a str.")
            if namespace:
                name = f"{namespace}.{name}"
            second = entry[1] if len(entry) > 1 else None
            descriptor = entry[2] if len(entry) > 2 else ParameterDescriptor()
            if not isinstance(descriptor, ParameterDescriptor):
                raise TypeError(f"Third element {descriptor} at index {index} in parameters "
                                "list is not a ParameterDescriptor.")
            if name in self._parameters:
                raise ParameterAlreadyDeclaredException([name])
            if len(entry) == 1:
                descriptor.dynamic_typing = True
            if isinstance(second, Parameter.Type):
                if second == Parameter.Type.NOT_SET:
                    raise ValueError(f"Cannot declare parameter {{{name}}} as statically typed "
                                     "of type NOT_SET")
                if descriptor.dynamic_typing:
                    raise ValueError(f"When declaring parameter {{{name}}} passing a descriptor "
                                     "with `dynamic_typing=True` is not allowed when the "
                                     "parameter type is provided")
                descriptor.type, default = second.value, None
            else:
                default = second
                if not descriptor.dynamic_typing:
                    descriptor.type = Parameter.Type.from_parameter_value(default).value
                    if descriptor.type == Parameter.Type.NOT_SET.value:
                        raise ValueError("Cannot declare a statically typed parameter with "
                                         "default value of type PARAMETER_NOT_SET")
            value = default
            if not ignore_override and name in self._parameter_overrides:
                value = self._parameter_overrides[name].value
            param = Parameter(name, value=value)
            descriptor.name = name
            if (not descriptor.dynamic_typing and param.type_ != Parameter.Type.NOT_SET
                    and param.type_.value != descriptor.type):
                raise InvalidParameterTypeException(param, Parameter.Type(descriptor.type).name)
            self._check_ranges(param, descriptor)
            self._run_callbacks([param])
            self._parameters[name] = param
            self._descriptors[name] = descriptor
            self.declared.append({"name": name, "default": default, "value": param.value,
                                  "type": Parameter.Type(descriptor.type).name,
                                  "description": descriptor.description,
                                  "read_only": descriptor.read_only})
            declared.append(param)
        return declared

    def _check_ranges(self, param: Parameter, descriptor: Any) -> None:
        for r in descriptor.integer_range:
            if param.type_ == Parameter.Type.INTEGER and not r.from_value <= param.value <= r.to_value:
                raise InvalidParameterValueException(param.name, param.value, "out of range")
        for r in descriptor.floating_point_range:
            if param.type_ == Parameter.Type.DOUBLE and not (
                    r.from_value - self.PARAM_REL_TOL <= param.value <= r.to_value + self.PARAM_REL_TOL):
                raise InvalidParameterValueException(param.name, param.value, "out of range")

    def _run_callbacks(self, params: list[Parameter]) -> None:
        for callback in self._on_set:
            result = callback(params)
            if not result.successful:
                raise InvalidParameterValueException(params[0].name, params[0].value,
                                                     result.reason)

    def undeclare_parameter(self, name: str) -> None:
        if name not in self._parameters:
            raise ParameterNotDeclaredException(name)
        if self._descriptors[name].read_only:
            raise ParameterImmutableException(name)
        del self._parameters[name], self._descriptors[name]

    def has_parameter(self, name: str) -> bool:
        return name in self._parameters

    def get_parameter(self, name: str) -> Parameter:
        if name in self._parameters:
            p = self._parameters[name]
            if p.type_ == Parameter.Type.NOT_SET and not self._descriptors[name].dynamic_typing:
                raise ParameterUninitializedException(name)
            return p
        if self._allow_undeclared:
            return Parameter(name, Parameter.Type.NOT_SET, None)
        raise ParameterNotDeclaredException(name)

    def get_parameters(self, names: list[str]) -> list[Parameter]:
        if not all(isinstance(n, str) for n in names):
            raise TypeError("All names must be instances of type str")
        return [self.get_parameter(n) for n in names]

    def get_parameter_or(self, name: str, alternative_value: Parameter | None = None) -> Parameter:
        if alternative_value is None:
            alternative_value = Parameter(name, Parameter.Type.NOT_SET)
        return self._parameters.get(name, alternative_value)

    def get_parameters_by_prefix(self, prefix: str) -> dict[str, Parameter]:
        prefix = prefix + "." if prefix else ""
        return {n[len(prefix):]: p for n, p in self._parameters.items() if n.startswith(prefix)}

    def describe_parameter(self, name: str):
        if name not in self._descriptors:
            raise ParameterNotDeclaredException(name)
        return self._descriptors[name]

    def describe_parameters(self, names: list[str]) -> list:
        return [self.describe_parameter(n) for n in names]

    def add_on_set_parameters_callback(self, callback) -> None:
        self._on_set.insert(0, callback)

    def remove_on_set_parameters_callback(self, callback) -> None:
        self._on_set.remove(callback)

    def set_parameters(self, parameter_list: list[Parameter]) -> list:
        from rcl_interfaces.msg import SetParametersResult

        results = []
        for p in parameter_list:
            if not isinstance(p, Parameter):
                raise TypeError(f"expected an rclpy Parameter, got {p!r}")
            if p.name not in self._parameters:
                if not self._allow_undeclared:
                    raise ParameterNotDeclaredException(p.name)
            else:
                d = self._descriptors[p.name]
                if d.read_only:
                    results.append(SetParametersResult(
                        successful=False, reason=f"Trying to set a read-only parameter: {p.name}."))
                    continue
                if not d.dynamic_typing and p.type_.value != d.type:
                    results.append(SetParametersResult(
                        successful=False, reason=f"Wrong parameter type, expected "
                        f"'{Parameter.Type(d.type)}' got '{p.type_}'"))
                    continue
            try:
                self._run_callbacks([p])
            except InvalidParameterValueException as exc:
                results.append(SetParametersResult(successful=False, reason=str(exc)))
                continue
            self._parameters[p.name] = p
            if p.name == "use_sim_time":
                self._apply_use_sim_time(p.value)
            results.append(SetParametersResult(successful=True))
        return results

    def _apply_use_sim_time(self, active: bool) -> None:
        self._clock._set_ros_time_is_active(bool(active))
        if active and not any(s.topic_name == "/clock" for s in self._subscriptions):
            from rosgraph_msgs.msg import Clock as ClockMsg

            def on_clock(msg) -> None:
                self._clock.set_ros_time_override(Time.from_msg(msg.clock))

            self.create_subscription(ClockMsg, "/clock", on_clock,
                                     QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))

    # topics and timers
    def resolve_topic_name(self, topic: str, *, only_expand: bool = False) -> str:
        if not isinstance(topic, str) or not topic or not _TOPIC.fullmatch(topic) or "//" in topic:
            raise InvalidTopicNameException(topic)
        if topic.startswith("~"):
            name = self.get_fully_qualified_name() + topic[1:]
        elif topic.startswith("/"):
            name = topic
        else:
            name = ("" if self._namespace == "/" else self._namespace) + "/" + topic
        if "{" in name or "}" in name:
            raise InvalidTopicNameException(topic)
        if only_expand:
            return name
        return self._remaps.get(topic, self._remaps.get(name, name))

    def create_publisher(self, msg_type, topic: str, qos_profile: QoSProfile | int, *,
                         callback_group: CallbackGroup | None = None, event_callbacks=None,
                         qos_overriding_options=None, publisher_class=Publisher) -> Publisher:
        self._check_alive()
        qos = _as_qos(qos_profile)
        check_is_valid_msg_type(msg_type)
        pub = publisher_class(self, msg_type, self.resolve_topic_name(topic), qos,
                              callback_group or self._default_group)
        self._publishers.append(pub)
        return pub

    def create_subscription(self, msg_type, topic: str, callback, qos_profile: QoSProfile | int,
                            *, callback_group: CallbackGroup | None = None, event_callbacks=None,
                            qos_overriding_options=None, raw: bool = False) -> Subscription:
        self._check_alive()
        qos = _as_qos(qos_profile)
        check_is_valid_msg_type(msg_type)
        if not callable(callback):
            raise TypeError(f"callback must be callable, got {callback!r}")
        sub = Subscription(self, msg_type, self.resolve_topic_name(topic), callback,
                           callback_group or self._default_group, qos, raw)
        self._subscriptions.append(sub)
        return sub

    def create_timer(self, timer_period_sec: float, callback, callback_group=None,
                     clock: Clock | None = None, autostart: bool = True) -> Timer:
        self._check_alive()
        period = float(timer_period_sec)
        if not math.isfinite(period) or period < 0:
            raise RCLError(f"invalid timer period {timer_period_sec!r}")
        if not callable(callback):
            raise TypeError(f"callback must be callable, got {callback!r}")
        timer = Timer(callback, callback_group or self._default_group, int(period * 1e9),
                      clock or self._clock, context=self._context, autostart=autostart)
        self._timers.append(timer)
        return timer

    def create_rate(self, frequency: float, clock: Clock | None = None) -> Rate:
        if frequency <= 0:
            raise ValueError("frequency must be > 0")
        return Rate(self.create_timer(1.0 / frequency, lambda: None, clock=clock))

    def create_guard_condition(self, callback, callback_group=None):
        raise NotImplementedError("the rclpy stand-in has no guard conditions")

    def destroy_publisher(self, publisher: Publisher) -> bool:
        if publisher in self._publishers:
            self._publishers.remove(publisher)
            publisher.destroy()
            return True
        return False

    def destroy_subscription(self, subscription: Subscription) -> bool:
        if subscription in self._subscriptions:
            self._subscriptions.remove(subscription)
            subscription.destroy()
            return True
        return False

    def destroy_timer(self, timer: Timer) -> bool:
        if timer in self._timers:
            self._timers.remove(timer)
            timer.destroy()
            return True
        return False

    def destroy_rate(self, rate: Rate) -> bool:
        rate.destroy()
        return True

    def destroy_node(self) -> None:
        for entity in self._publishers + self._subscriptions + self._timers:
            entity.destroy()
        self.final = self.report()  # what it had, for the harness
        self._publishers, self._subscriptions, self._timers = [], [], []
        self._destroyed = True

    def _check_alive(self) -> None:
        if self._destroyed:
            raise RuntimeError(f"node {self._name} is destroyed")

    def count_publishers(self, topic_name: str) -> int:
        name = self.resolve_topic_name(topic_name)
        return sum(1 for n in _standin.NODES if not n._destroyed
                   for p in n.publishers if p.topic_name == name)

    def count_subscribers(self, topic_name: str) -> int:
        name = self.resolve_topic_name(topic_name)
        return sum(1 for s in _standin.SUBSCRIPTIONS if s.topic_name == name)

    def get_topic_names_and_types(self, no_demangle: bool = False) -> list:
        return []

    def get_node_names(self) -> list[str]:
        return [n.get_name() for n in _standin.NODES if not n._destroyed]

    def report(self) -> dict:
        """What this node declared and created (the harness writes it as JSON)."""
        if getattr(self, "final", None) is not None:
            return self.final

        def qos(q: QoSProfile) -> dict:
            return q.as_dict()

        def type_name(cls) -> str:
            return cls._type_name

        return {
            "name": self._name, "namespace": self._namespace,
            "class": f"{type(self).__module__}.{type(self).__qualname__}",
            "parameters": self.declared,
            "publishers": [{"topic": p.topic_name, "type": type_name(p.msg_type),
                            "qos": qos(p.qos_profile), "published": p.published}
                           for p in self._publishers],
            "subscriptions": [{"topic": s.topic_name, "type": type_name(s.msg_type),
                               "qos": qos(s.qos_profile), "raw": s.raw,
                               "received": s.received}
                              for s in self._subscriptions],
            "timers": [{"period_s": t.timer_period_ns / 1e9, "calls": t.calls}
                       for t in self._timers],
        }
