# Inverse-dynamics joint loads in one mocap frame: load OF THE PARENT ON THE CHILD at each joint.
# Arrays have one entry per name, in the order of `names` (loadcarriage_ros.core.types.JOINTS).
# header.stamp: the mocap frame's time.
std_msgs/Header header
uint32 frame                  # mocap frame index
string[] names                # joint names

float64[] force_x             # N, global X
float64[] force_y             # N, global Y
float64[] moment              # N*m, about +Z
float64[] power               # W, P = M (omega_child - omega_parent)

# Whole-body residual (sum of external wrenches minus rate of change of momentum), N and N*m.
float64 residual_force_x
float64 residual_force_y
float64 residual_moment
