"""A peer process for the interface round-trip test.

Republishes every fountain_msgs/SimStats it receives on ``stats_in`` to ``stats_out`` (with ``step``
incremented, so the test can tell the echo from its own message), and serves a LoadScene service
``load_scene`` that accepts the built-in name ``fountain`` and refuses anything else, naming the key.
"""
import rclpy
from rclpy.node import Node

from fountain_msgs.msg import SimStats
from fountain_msgs.srv import LoadScene


class InterfaceEcho(Node):
    def __init__(self):
        super().__init__("interface_echo")
        self.pub = self.create_publisher(SimStats, "stats_out", 10)
        self.create_subscription(SimStats, "stats_in", self.on_stats, 10)
        self.create_service(LoadScene, "load_scene", self.on_load)
        self.get_logger().info("interface_echo ready")

    def on_stats(self, msg: SimStats):
        msg.step += 1
        self.pub.publish(msg)

    def on_load(self, request: LoadScene.Request, response: LoadScene.Response):
        given = [k for k in ("name", "path", "yaml") if getattr(request, k)]
        if given == ["name"] and request.name == "fountain":
            response.success, response.message = True, "loaded built-in scene 'fountain'"
        else:
            response.success = False
            response.message = f"name: unknown scene {request.name!r} (allowed: fountain)"
        return response


def main():
    rclpy.init()
    node = InterfaceEcho()
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
