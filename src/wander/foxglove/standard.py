"""Odometry as Foxglove's standard schemas, so the 3D panel draws the robot
and its path: a ``foxglove.PoseInFrame`` (the pose in the odometry frame), a
``foxglove.FrameTransform`` (odom -> base_link) and the path walked so far as
a ``foxglove.PosesInFrame`` (a pose every ``min_step_m``, the latest
``max_points``). The yaw becomes a
quaternion about z: (0, 0, sin(yaw/2), cos(yaw/2)).

Pure: builds SDK message objects from an Odometry, nothing else.
"""

from __future__ import annotations

import math

from foxglove.messages import FrameTransform, Pose, PoseInFrame, PosesInFrame, Quaternion, Timestamp, Vector3

from wander.bus.messages import Odometry

ODOM_FRAME = "odom"
BASE_FRAME = "base_link"


def yaw_quaternion(yaw: float) -> Quaternion:
    return Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2.0), w=math.cos(yaw / 2.0))


def pose_in_frame(odom: Odometry) -> PoseInFrame:
    return PoseInFrame(timestamp=Timestamp.from_epoch_secs(odom.stamp), frame_id=ODOM_FRAME,
                       pose=Pose(position=Vector3(x=odom.x, y=odom.y, z=0.0), orientation=yaw_quaternion(odom.yaw)))


def frame_transform(odom: Odometry) -> FrameTransform:
    return FrameTransform(timestamp=Timestamp.from_epoch_secs(odom.stamp), parent_frame_id=ODOM_FRAME, child_frame_id=BASE_FRAME,
                          translation=Vector3(x=odom.x, y=odom.y, z=0.0), rotation=yaw_quaternion(odom.yaw))


class PathTrail:
    """The path walked: a pose each time the robot moved ``min_step_m``;
    a jump back in time (a replay that loops) starts a new path."""

    def __init__(self, min_step_m: float = 0.02, max_points: int = 5000):
        self.min_step_m, self.max_points = min_step_m, max_points
        self.points: list[tuple[float, float, float]] = []
        self._last_stamp: float | None = None

    def add(self, odom: Odometry) -> bool:
        """True when the path changed."""
        if self._last_stamp is not None and odom.stamp < self._last_stamp - 1.0:
            self.points.clear()
        self._last_stamp = odom.stamp
        if self.points:
            x, y, _ = self.points[-1]
            if math.hypot(odom.x - x, odom.y - y) < self.min_step_m:
                return False
        self.points.append((odom.x, odom.y, odom.yaw))
        del self.points[:-self.max_points]
        return True

    def message(self, stamp: float) -> PosesInFrame:
        return PosesInFrame(timestamp=Timestamp.from_epoch_secs(stamp), frame_id=ODOM_FRAME,
                            poses=[Pose(position=Vector3(x=x, y=y, z=0.0), orientation=yaw_quaternion(yaw))
                                   for x, y, yaw in self.points])
