"""One populated sample of every custom message, shared by the publisher process and the test."""

from __future__ import annotations

from typing import Any


def samples() -> dict[str, Any]:
    from geometry_msgs.msg import Wrench

    from coop_stewart_msgs import msg as m

    obj = m.ObjectState(step=17)
    obj.header.frame_id = "world"
    obj.header.stamp.sec, obj.header.stamp.nanosec = 3, 250_000_000
    obj.pose.position.x, obj.pose.position.z = 0.1, 1.0
    obj.pose.orientation.w = 1.0
    obj.twist.angular.y = -0.25
    obj.accel.linear.z = 9.5
    legs = m.LegForces(step=17, part="command", force=[float(i) for i in range(12)])
    legs.saturated = [i % 5 == 0 for i in range(12)]
    legs.header.frame_id = "world"
    contrib = m.PlatformContribution(step=17, platform=2, cond_h=3.5)
    contrib.apparent_inertia = [float(i) for i in range(36)]
    contrib.bias_wrench = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
    contrib.leg_length = [2.0] * 6
    contrib.leg_velocity = [0.01 * i for i in range(6)]
    contrib.leg_force = [-100.0 * i for i in range(6)]
    contrib.header.frame_id = "platform2_grasp"
    cw = m.ContactWrenches(step=17, frame_id=["platform1_grasp", "platform2_grasp"])
    w1, w2 = Wrench(), Wrench()
    w1.force.z, w2.torque.x = 981.0, -12.5
    cw.wrench = [w1, w2]
    cw.header.frame_id = "world"
    cs = m.ControllerState(step=17, names=["x[m]", "y[m]"], reference=[1.0, 2.0])
    cs.feedback, cs.error, cs.output = [1.5, 2.5], [0.5, 0.5], [-3.0, 4.0]
    cs.header.frame_id = "world"
    rs = m.RunStatus(step=17, state=m.RunStatus.FAULT, node="coordinator", message="leg 3 stuck")
    rs.header.frame_id = "world"
    return {
        "ObjectState": obj,
        "LegForces": legs,
        "PlatformContribution": contrib,
        "ContactWrenches": cw,
        "ControllerState": cs,
        "RunStatus": rs,
    }
