"""Stand-in for habitat_sim.physics: object handles and enums habitat-lab names at import time."""
import enum


class ManagedRigidObject:
    pass


class ManagedArticulatedObject:
    pass


class ManagedBulletArticulatedObject(ManagedArticulatedObject):
    pass


class VelocityControl:
    pass


class JointMotorSettings:
    pass


class MotionType(enum.Enum):
    UNDEFINED = -1
    STATIC = 0
    KINEMATIC = 1
    DYNAMIC = 2


class JointType(enum.Enum):
    Invalid = -1
    Revolute = 0
    Prismatic = 1


class RaycastResults:
    pass


class ManagedRigidObjectWrapper(ManagedRigidObject):
    pass


class RigidObjectManager:
    pass


class ArticulatedObjectManager:
    pass


class CollisionGroupHelper:
    pass


class CollisionGroups(enum.IntFlag):
    Default = 1
    Static = 2
    Kinematic = 4
    Dynamic = 8


class RigidConstraintSettings:
    pass


class RigidConstraintType(enum.Enum):
    PointToPoint = 0
    Fixed = 1
