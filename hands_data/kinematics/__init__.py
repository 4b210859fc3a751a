"""Rotations and forward kinematics."""

from hands_data.kinematics.fk import fk, fk_naive, topological_order
from hands_data.kinematics.rotations import (
    EULER_ORDERS,
    euler_to_rotmat,
    euler_to_unitquat,
    rot6d_to_rotmat,
    rotmat_to_euler,
    rotmat_to_rot6d,
    rotmat_to_unitquat,
    unitquat_multiply,
    unitquat_to_euler,
    unitquat_to_rotmat,
)

__all__ = [
    "EULER_ORDERS",
    "euler_to_rotmat",
    "euler_to_unitquat",
    "fk",
    "fk_naive",
    "rot6d_to_rotmat",
    "rotmat_to_euler",
    "rotmat_to_rot6d",
    "rotmat_to_unitquat",
    "topological_order",
    "unitquat_multiply",
    "unitquat_to_euler",
    "unitquat_to_rotmat",
]
