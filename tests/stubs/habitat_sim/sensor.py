"""Stand-in for habitat_sim.sensor: sensor classes used in habitat-lab's annotations."""
import enum


class SensorSpec:
    pass


class CameraSensorSpec(SensorSpec):
    pass


class Sensor:
    pass


class CameraSensor(Sensor):
    pass


class EquirectangularSensorSpec(CameraSensorSpec):
    pass


class FisheyeSensorDoubleSphereSpec(CameraSensorSpec):
    pass


class SensorType(enum.Enum):
    NONE = 0
    COLOR = 1
    DEPTH = 2
    SEMANTIC = 4


class SensorSubType(enum.Enum):
    NONE = 0
    PINHOLE = 1
    ORTHOGRAPHIC = 2
    FISHEYE = 3
    EQUIRECTANGULAR = 4


class FisheyeSensorModelType(enum.Enum):
    DOUBLE_SPHERE = 0
