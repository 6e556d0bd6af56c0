# Forces the backpack applies to the trunk through its straps, and its resultant wrench.
# header.stamp: the mocap frame's time.
std_msgs/Header header
uint32 frame                  # mocap frame index

# Strap forces ON THE TRUNK, pack frame components (normal x_p, tangential y_p), N.
float64 shoulder_normal
float64 shoulder_tangential
float64 hip_normal
float64 hip_tangential

# Resultant pack wrench on the trunk at the trunk COM, global sagittal frame (paper's eq 9).
float64 resultant_x           # N
float64 resultant_y           # N
float64 resultant_moment      # N*m, about +Z
