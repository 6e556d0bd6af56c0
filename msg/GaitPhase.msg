# Foot contact of one mocap frame: the input of the ground-reaction split (MODEL.md, double
# support), published by the kinematics node once per frame for the inverse-dynamics node.
# header.stamp: the mocap frame's time.
std_msgs/Header header
uint32 frame                  # mocap frame index

bool stance_right             # right foot on the ground
bool stance_left              # left foot on the ground
float64 ds_progress           # 0 at the leading foot's heel strike .. 1 at the trailing toe-off; NaN outside double support
int8 leading                  # foot that struck last in double support: 0 right, 1 left, -1 none
float64 ds_duration           # double-support duration the progress uses, s (predicted when streaming); NaN outside
