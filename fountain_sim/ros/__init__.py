"""ROS 2 side of fountain_sim: the simulation node, the Rerun bridge and their shared pieces.

The topic names below are the one place both nodes (and tests, benchmarks) take them from.
This module imports nothing from ROS, so importing the names is free.
"""

#: sensor_msgs/PointCloud2, the alive fluid particles (see ``pointcloud.FIELDS``).
PARTICLES_TOPIC = "/fountain/particles"
#: fountain_msgs/SimStats, a few times a second.
STATS_TOPIC = "/fountain/stats"
#: visualization_msgs/MarkerArray, transient-local, published once per scene: basin, nozzle, domain.
GEOMETRY_TOPIC = "/fountain/geometry"
#: rosgraph_msgs/Clock, simulation time, when the node's ``publish_clock`` is true.
CLOCK_TOPIC = "/clock"

#: Default node name of the simulation node (``fountain_sim``) and of the bridge (``fountain_bridge``).
SIM_NODE_NAME = "fountain_sim"
BRIDGE_NODE_NAME = "fountain_bridge"
#: Log line the simulation node prints once, when its first cloud is out (tests wait for it).
FIRST_CLOUD_LOG = "first cloud published"
#: Namespace of the invisible SPHERE marker in the geometry MarkerArray whose scale is the particle
#: diameter [m] (PointCloud2 has no point size; the bridge draws radii from it).
PARTICLE_MARKER_NS = "particle"
