# Sagittal kinematics of the named body segments in one mocap frame.
# Frame of the paper (MODEL.md "Frames and segments"): X forward, Y up, angles counter-clockwise
# about +Z from +X. SI units. Every array has one entry per name, in the order of `names`.
# header.stamp: the mocap frame's time; header.frame_id: the sagittal world frame.
std_msgs/Header header
uint32 frame                  # mocap frame index (0-based)
string[] names                # segment names (loadcarriage_ros.core.types.SEGMENTS)

# Segment endpoints (raw or filtered, see `filtered`), m.
float64[] proximal_x
float64[] proximal_y
float64[] distal_x
float64[] distal_y

# Centre of mass (m) and segment angle (rad, proximal -> distal axis from +X).
float64[] com_x
float64[] com_y
float64[] angle

# Optional derivatives: empty arrays when not computed, otherwise one entry per name.
float64[] com_vx              # m/s
float64[] com_vy              # m/s
float64[] omega               # rad/s
float64[] com_ax              # m/s^2
float64[] com_ay              # m/s^2
float64[] alpha               # rad/s^2

float64 floor_y               # height of the walking surface, m
bool filtered                 # true: endpoints are low-pass filtered; false: raw
bool valid                    # false: frame unusable (too many gaps); downstream ignores it
uint32 filled                 # number of coordinates filled in by gap filling in this frame
