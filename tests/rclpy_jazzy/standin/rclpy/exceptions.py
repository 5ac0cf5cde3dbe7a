"""rclpy.exceptions (the ones parameters and types raise)."""

from __future__ import annotations


class NotInitializedException(Exception):
    pass


class NoTypeSupportImportedException(Exception):
    pass


class NameValidationException(Exception):
    pass


class InvalidNamespaceException(NameValidationException):
    pass


class InvalidNodeNameException(NameValidationException):
    pass


class InvalidTopicNameException(NameValidationException):
    pass


class ParameterException(Exception):
    pass


class ParameterNotDeclaredException(ParameterException):
    def __init__(self, parameters, *args):
        super().__init__("Invalid access to undeclared parameter(s)", parameters, *args)


class ParameterAlreadyDeclaredException(ParameterException):
    def __init__(self, parameters, *args):
        super().__init__("Parameter(s) already declared", parameters, *args)


class InvalidParameterException(ParameterException):
    def __init__(self, parameter, *args):
        super().__init__("Invalid parameter name", parameter, *args)


class InvalidParameterValueException(ParameterException):
    def __init__(self, parameter, value, reason, *args):
        super().__init__(f"Invalid parameter value ({value}) for parameter. Reason: {reason}", parameter, *args)


class InvalidParameterTypeException(ParameterException):
    def __init__(self, desired_parameter, expected_type, *args):
        super().__init__(
            f"Trying to set parameter '{desired_parameter._name}' to '{desired_parameter._value}'"
            f" of type '{desired_parameter._type_.name}', expecting type '{expected_type}'", *args)


class ParameterImmutableException(ParameterException):
    def __init__(self, parameter, *args):
        super().__init__("Attempted to modify read-only parameter", parameter, *args)


class ParameterUninitializedException(ParameterException):
    def __init__(self, parameter, *args):
        super().__init__(f"The parameter '{parameter}' is not initialized", *args)


class ROSInterruptException(Exception):
    pass
