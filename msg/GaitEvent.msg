# A gait event detected from foot kinematics.
# header.stamp: the time of the event (the mocap frame at which it occurred).
uint8 HEEL_STRIKE=0
uint8 TOE_OFF=1

std_msgs/Header header
uint8 type                    # HEEL_STRIKE or TOE_OFF
string foot                   # "right" or "left"
uint32 frame                  # mocap frame index of the event
