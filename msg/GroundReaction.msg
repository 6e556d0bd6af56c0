# Ground reaction on one foot in one mocap frame: force of the ground ON the foot.
# header.stamp: the mocap frame's time.
std_msgs/Header header
uint32 frame                  # mocap frame index
string foot                   # "right" or "left"
bool in_contact               # foot on the ground in this frame

float64 force_x               # N, global X (forward)
float64 force_y               # N, global Y (up)
float64 cop_x                 # centre of pressure on the floor, m
float64 cop_y                 # m (the floor height)
float64 moment_ankle          # ground moment about this foot's ankle joint centre, N*m about +Z
float64 ds_progress           # 0..1 through double support (transfer rule); NaN outside double support
