"""Node, Publisher, Subscription and Timer on Cyclone DDS, shaped like rclpy's."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterable
from typing import Any

from cyclonedds._clayer import ddspy_take, ddspy_write
from cyclonedds.core import InstanceState, ReadCondition, SampleState, ViewState
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader

from hato.graph import msgs
from hato.graph.args import RosArgs, load_params_file, parse_ros_args, split_ros_args
from hato.graph.clock import Clock
from hato.graph.context import Context, dds_qos, default_context, delete_entity, pad4
from hato.graph.logging import Logger, parse_level
from hato.graph.names import resolve, validate_namespace, validate_node_name
from hato.graph.params import (
    InvalidParameterValueException,
    Parameter,
    ParameterAlreadyDeclaredException,
    ParameterDescriptor,
    ParameterImmutableException,
    ParameterNotDeclaredException,
    SetParametersResult,
    coerce,
)
from hato.graph.qos import QoSProfile, as_profile, qos_profile_clock_subscription

_ANY = SampleState.Any | ViewState.Any | InstanceState.Any
_TAKE_BATCH = 64


class CallbackGroup:
    """Callbacks of one mutually exclusive group never run at the same time."""

    reentrant = False

    def __init__(self) -> None:
        self.lock = threading.Lock()


class MutuallyExclusiveCallbackGroup(CallbackGroup):
    pass


class ReentrantCallbackGroup(CallbackGroup):
    reentrant = True


class Publisher:
    def __init__(self, node: Node, msg_type: type, topic: str, qos: QoSProfile) -> None:
        self.node = node
        self.msg_type = msg_type
        self.type_name = msgs.type_name_of(msg_type)
        self.topic_name = topic
        self.qos_profile = qos
        msgs.prepare(self.type_name)
        ctx = node.context
        self._writer = DataWriter(ctx.participant, ctx.topic("rt" + topic, self.type_name),
                                  qos=dds_qos(qos, self.type_name))
        self.guid = self._writer.guid

    @property
    def topic(self) -> str:
        return self.topic_name

    def publish(self, msg: Any) -> None:
        """Publish a message of this publisher's type, or its serialized CDR bytes."""
        if isinstance(msg, bytes | bytearray | memoryview):
            data = bytes(msg)
            if len(data) < 4 or data[0] != 0 or data[1] not in (0, 1):
                raise ValueError(f"publish on {self.topic_name}: bytes are not CDR (bad header)")
        else:
            got = getattr(type(msg), "__msgtype__", None)
            if got != self.type_name:
                raise TypeError(
                    f"publisher on {self.topic_name} takes {self.type_name}, "
                    f"got {got or type(msg).__name__}"
                )
            data = msgs.serialize(msg, self.type_name)
        ret = ddspy_write(self._writer._ref, pad4(data))
        if ret == -3:  # DDS_RETCODE_BAD_PARAMETER: the bytes do not parse as the type
            raise ValueError(f"publish on {self.topic_name}: bytes are not a valid {self.type_name}")
        if ret < 0:
            raise RuntimeError(f"DDS write on {self.topic_name} failed with code {ret}")

    def get_subscription_count(self) -> int:
        return len(self._writer.get_matched_subscriptions())

    def wait_for_all_acked(self, timeout: Any = None) -> bool:
        """Block until every matched reliable reader has acknowledged everything published so
        far (rclpy's method; ``timeout`` a Duration or seconds, None or negative: forever)."""
        ns = getattr(timeout, "nanoseconds", None)
        if ns is None:
            ns = -1 if timeout is None else int(float(timeout) * 1e9)
        return bool(self._writer.wait_for_acks(ns if ns >= 0 else 2**63 - 1))

    def destroy(self) -> None:
        delete_entity(self._writer)


class Subscription:
    def __init__(self, node: Node, msg_type: type, topic: str, callback: Callable, qos: QoSProfile,
                 raw: bool, group: CallbackGroup) -> None:
        self.node = node
        self.msg_type = msg_type
        self.type_name = msgs.type_name_of(msg_type)
        self.topic_name = topic
        self.callback = callback
        self.qos_profile = qos
        self.raw = raw
        self.callback_group = group
        self.decode_errors = 0
        msgs.prepare(self.type_name)
        ctx = node.context
        self._reader = DataReader(ctx.participant, ctx.topic("rt" + topic, self.type_name),
                                  qos=dds_qos(qos, self.type_name))
        self.condition = ReadCondition(self._reader, _ANY)
        self.guid = self._reader.guid
        self.busy = False

    @property
    def topic(self) -> str:
        return self.topic_name

    def get_publisher_count(self) -> int:
        return len(self._reader.get_matched_publications())

    def take(self) -> list[tuple[bytes, int]]:
        """Every waiting sample as (CDR bytes, source timestamp ns)."""
        out: list[tuple[bytes, int]] = []
        while True:
            got = ddspy_take(self._reader._ref, _ANY, _TAKE_BATCH)
            if isinstance(got, int):
                if got < 0:
                    raise RuntimeError(f"DDS take on {self.topic_name} failed with code {got}")
                return out
            out.extend((data, info.source_timestamp) for data, info in got if info.valid_data)
            if len(got) < _TAKE_BATCH:
                return out

    def dispatch(self, samples: Iterable[tuple[bytes, int]]) -> None:
        for data, _ts in samples:
            if self.raw:
                self.callback(data)
                continue
            try:
                msg = msgs.deserialize(data, self.type_name)
            except ValueError as exc:
                self.decode_errors += 1
                self.node.get_logger().error(
                    f"dropped a message on {self.topic_name} that does not decode as "
                    f"{self.type_name} ({self.decode_errors} so far): {exc}",
                    throttle_duration_sec=1.0,
                )
                continue
            self.callback(msg)

    def destroy(self) -> None:
        delete_entity(self.condition)
        delete_entity(self._reader)


class Timer:
    def __init__(self, period_sec: float, callback: Callable, clock: Clock, group: CallbackGroup,
                 autostart: bool = True) -> None:
        if not period_sec > 0:
            raise ValueError(f"timer period must be positive, got {period_sec!r}")
        self.timer_period_ns = int(round(period_sec * 1e9))
        self.callback = callback
        self.clock = clock
        self.callback_group = group
        self._canceled = not autostart
        self._next = clock.now_ns() + self.timer_period_ns
        self.busy = False

    @property
    def is_canceled(self) -> bool:
        return self._canceled

    def cancel(self) -> None:
        self._canceled = True

    def reset(self) -> None:
        self._canceled = False
        self._next = self.clock.now_ns() + self.timer_period_ns

    def time_until_next_call(self) -> int | None:
        """Nanoseconds until due (None when canceled or when time only moves with /clock)."""
        if self._canceled:
            return None
        return self._next - self.clock.now_ns()

    def is_ready(self) -> bool:
        if self._canceled:
            return False
        now = self.clock.now_ns()
        if now < self._next - 2 * self.timer_period_ns:  # simulated time went back (a reset)
            self._next = now + self.timer_period_ns
        return now >= self._next

    def call(self) -> None:
        now = self.clock.now_ns()
        self._next += self.timer_period_ns
        if self._next <= now:  # fell behind: skip the missed periods, as rcl does
            missed = (now - self._next) // self.timer_period_ns + 1
            self._next += missed * self.timer_period_ns
        self.callback()

    def destroy(self) -> None:
        self.cancel()


class Node:
    """A ROS 2 node: parameters, publishers, subscriptions and timers on the shared participant."""

    def __init__(
        self,
        node_name: str,
        *,
        context: Context | None = None,
        cli_args: list[str] | None = None,
        namespace: str | None = None,
        use_global_arguments: bool = True,
        enable_rosout: bool = True,
        start_parameter_services: bool = True,
        parameter_overrides: list[Parameter] | None = None,
        allow_undeclared_parameters: bool = False,
        automatically_declare_parameters_from_overrides: bool = False,
    ) -> None:
        self.context = context or default_context
        if not self.context.ok():
            raise RuntimeError("hato.graph.init() must be called before creating a node")
        _plain, ros = split_ros_args(list(cli_args or []))
        node_args = parse_ros_args(ros)
        args = self.context.global_args.extend(node_args) if use_global_arguments else node_args
        self._args = args
        name = validate_node_name(node_name)
        ns = validate_namespace(namespace or "/")
        for target, src, dst in args.remaps:
            if target in (None, name) and src == "__node":
                name = validate_node_name(dst)
            elif target in (None, node_name) and src == "__ns":
                ns = validate_namespace(dst)
        self._name, self._namespace = name, ns
        self._logger = Logger(name if ns == "/" else f"{ns[1:].replace('/', '.')}.{name}")
        if args.log_level:
            self._logger.set_level(parse_level(args.log_level))
        self._allow_undeclared = allow_undeclared_parameters
        self._parameters: dict[str, Parameter] = {}
        self._descriptors: dict[str, Any] = {}
        self._on_set: list[Callable] = []
        self._overrides = self._collect_overrides(args, parameter_overrides or [])
        self.publishers: list[Publisher] = []
        self.subscriptions: list[Subscription] = []
        self.timers: list[Timer] = []
        self.default_callback_group = MutuallyExclusiveCallbackGroup()
        self._clock = Clock()
        self._clock_sub: Subscription | None = None
        self._executor = None
        self._destroyed = False
        if automatically_declare_parameters_from_overrides:
            for pname, value in self._overrides.items():
                self.declare_parameter(pname, value)
        self.declare_parameter("use_sim_time", False, ParameterDescriptor(
            description="follow simulated time from /clock instead of the system clock"))
        self.context.add_node(self)

    # --- identity ----------------------------------------------------------------------------
    def get_name(self) -> str:
        return self._name

    def get_namespace(self) -> str:
        return self._namespace

    def get_fully_qualified_name(self) -> str:
        return f"{self._namespace.rstrip('/')}/{self._name}"

    def get_logger(self) -> Logger:
        return self._logger

    def get_clock(self) -> Clock:
        return self._clock

    @property
    def executor(self):
        return self._executor

    @executor.setter
    def executor(self, value) -> None:
        self._executor = value

    # --- parameters --------------------------------------------------------------------------
    def _collect_overrides(self, args: RosArgs, given: list[Parameter]) -> dict[str, Any]:
        fqn = f"{self._namespace.rstrip('/')}/{self._name}"
        out: dict[str, Any] = {p.name: p.value for p in given}
        for path in args.params_files:
            out.update(load_params_file(path, fqn))
        for target, pname, value in args.params:
            if target in (None, self._name, fqn):
                out[pname] = value
        return out

    def declare_parameter(self, name: str, value: Any = None, descriptor: Any = None,
                          ignore_override: bool = False) -> Parameter:
        if name in self._parameters:
            raise ParameterAlreadyDeclaredException(name)
        if isinstance(value, Parameter.Type):  # rclpy allows declaring by type only
            declared, value = value, None
        else:
            declared = Parameter.Type.from_parameter_value(value)
        desc = descriptor if descriptor is not None else ParameterDescriptor()
        desc.name = name
        if not ignore_override and name in self._overrides:
            given = self._overrides[name]
            try:
                value = coerce(name, declared, given)
            except Exception as exc:
                raise type(exc)(f"node {self.get_fully_qualified_name()}: {exc}") from None
            if declared == Parameter.Type.NOT_SET:
                declared = Parameter.Type.from_parameter_value(value)
        desc.type = int(declared)
        param = Parameter(name, declared, value)
        self._parameters[name] = param
        self._descriptors[name] = desc
        if name == "use_sim_time":
            self._set_use_sim_time(bool(value))
        return param

    def declare_parameters(self, namespace: str, parameters: list[tuple]) -> list[Parameter]:
        out = []
        for entry in parameters:
            pname = f"{namespace}.{entry[0]}" if namespace else entry[0]
            out.append(self.declare_parameter(pname, *entry[1:]))
        return out

    def has_parameter(self, name: str) -> bool:
        return name in self._parameters

    def get_parameter(self, name: str) -> Parameter:
        try:
            return self._parameters[name]
        except KeyError:
            if self._allow_undeclared:
                return Parameter(name, Parameter.Type.NOT_SET, None)
            raise ParameterNotDeclaredException(name, self.get_fully_qualified_name()) from None

    def get_parameters(self, names: list[str]) -> list[Parameter]:
        return [self.get_parameter(n) for n in names]

    def get_parameter_or(self, name: str, alternative_value: Parameter | None = None) -> Parameter:
        return self._parameters.get(name, alternative_value)

    def describe_parameter(self, name: str) -> Any:
        self.get_parameter(name)
        return self._descriptors[name]

    def add_on_set_parameters_callback(self, callback: Callable) -> None:
        self._on_set.append(callback)

    def set_parameters(self, parameters: list[Parameter]) -> list[SetParametersResult]:
        results = []
        for p in parameters:
            try:
                current = self.get_parameter(p.name)
                if self._descriptors.get(p.name) is not None and self._descriptors[p.name].read_only:
                    raise ParameterImmutableException(f"parameter {p.name!r} is read-only")
                value = coerce(p.name, current.type_, p.value)
                new = Parameter(p.name, current.type_ if current.type_ else None, value)
                for cb in self._on_set:
                    res = cb([new])
                    if res is not None and not res.successful:
                        raise InvalidParameterValueException(
                            f"parameter {p.name!r} rejected: {res.reason}")
                self._parameters[p.name] = new
                if p.name == "use_sim_time":
                    self._set_use_sim_time(bool(value))
                results.append(SetParametersResult(True))
            except Exception as exc:  # noqa: BLE001 - reported per parameter, as rclpy does
                results.append(SetParametersResult(False, str(exc)))
        return results

    def _set_use_sim_time(self, active: bool) -> None:
        self._clock.set_sim_time(active)
        if active and self._clock_sub is None:
            Clock_ = msgs.get_message("rosgraph_msgs/msg/Clock")

            def on_clock(msg: Any) -> None:
                self._clock.set_sim_ns(int(msg.clock.sec) * 1_000_000_000 + int(msg.clock.nanosec))

            self._clock_sub = self.create_subscription(
                Clock_, "/clock", on_clock, qos_profile_clock_subscription,
                callback_group=ReentrantCallbackGroup())

    # --- entities ----------------------------------------------------------------------------
    def resolve_topic_name(self, topic: str) -> str:
        fqn = resolve(topic, self._namespace, self._name)
        for target, src, dst in self._args.remaps:
            if src.startswith("__") or target not in (None, self._name):
                continue
            if resolve(src, self._namespace, self._name) == fqn:
                return resolve(dst, self._namespace, self._name)
        return fqn

    def create_publisher(self, msg_type: type, topic: str, qos_profile: QoSProfile | int, *,
                         callback_group: Any = None, **_ignored: Any) -> Publisher:
        self._check_alive()
        pub = Publisher(self, _check_type(msg_type), self.resolve_topic_name(topic),
                        as_profile(qos_profile))
        self.publishers.append(pub)
        self.context.publish_graph()
        return pub

    def create_subscription(self, msg_type: type, topic: str, callback: Callable,
                            qos_profile: QoSProfile | int, *, callback_group: Any = None,
                            raw: bool = False, **_ignored: Any) -> Subscription:
        self._check_alive()
        if not callable(callback):
            raise TypeError(f"subscription callback for {topic!r} is not callable")
        sub = Subscription(self, _check_type(msg_type), self.resolve_topic_name(topic), callback,
                           as_profile(qos_profile), raw, callback_group or self.default_callback_group)
        self.subscriptions.append(sub)
        self.context.publish_graph()
        self._wake()
        return sub

    def create_timer(self, timer_period_sec: float, callback: Callable, callback_group: Any = None,
                     clock: Clock | None = None, autostart: bool = True) -> Timer:
        self._check_alive()
        timer = Timer(timer_period_sec, callback, clock or self._clock,
                      callback_group or self.default_callback_group, autostart)
        self.timers.append(timer)
        self._wake()
        return timer

    def create_rate(self, frequency: float, clock: Clock | None = None) -> Rate:
        return Rate(frequency, clock or self._clock)

    def destroy_publisher(self, pub: Publisher) -> bool:
        if pub in self.publishers:
            self.publishers.remove(pub)
            pub.destroy()
            self.context.publish_graph()
            return True
        return False

    def destroy_subscription(self, sub: Subscription) -> bool:
        if sub in self.subscriptions:
            self.subscriptions.remove(sub)
            self._wake()
            sub.destroy()
            self.context.publish_graph()
            return True
        return False

    def destroy_timer(self, timer: Timer) -> bool:
        if timer in self.timers:
            self.timers.remove(timer)
            timer.destroy()
            return True
        return False

    def count_publishers(self, topic: str) -> int:
        fqn = self.resolve_topic_name(topic)
        return max((s.get_publisher_count() for s in self.subscriptions if s.topic_name == fqn),
                   default=0)

    def count_subscribers(self, topic: str) -> int:
        fqn = self.resolve_topic_name(topic)
        return max((p.get_subscription_count() for p in self.publishers if p.topic_name == fqn),
                   default=0)

    def destroy_node(self) -> None:
        if self._destroyed:
            return
        self._destroyed = True
        if self._executor is not None:
            self._executor.remove_node(self)
        for t in self.timers:
            t.destroy()
        for s in self.subscriptions:
            s.destroy()
        for p in self.publishers:
            p.destroy()
        self.timers, self.subscriptions, self.publishers = [], [], []
        self.context.remove_node(self)

    def _check_alive(self) -> None:
        if self._destroyed:
            raise RuntimeError(f"node {self.get_fully_qualified_name()} was destroyed")

    def _wake(self) -> None:
        if self._executor is not None:
            self._executor.wake()


class Rate:
    """Sleep to keep a loop at a frequency (on the node's clock)."""

    def __init__(self, frequency: float, clock: Clock) -> None:
        if not frequency > 0:
            raise ValueError(f"rate must be positive, got {frequency!r}")
        self._period = 1.0 / frequency
        self._clock = clock
        self._next = time.monotonic() + self._period

    def sleep(self) -> None:
        delay = self._next - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        self._next = max(self._next + self._period, time.monotonic())


def _check_type(msg_type: Any) -> type:
    if not isinstance(msg_type, type) or not getattr(msg_type, "__msgtype__", None):
        raise TypeError(
            f"{msg_type!r} is not a message class; use hato.graph.msgs.get_message('pkg/msg/Type')"
        )
    return msg_type
