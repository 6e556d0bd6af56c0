# Mechanical energy expenditure of one gait cycle (Aleshinsky 1986; MODEL.md "Energetics").
# header.stamp: the time at which the cycle closed (its end).
std_msgs/Header header
uint32 cycle                  # gait cycle index (0-based)
builtin_interfaces/Time start # first heel strike of the cycle
builtin_interfaces/Time end   # next heel strike of the same foot

string[] joints               # joint names; arrays below have one entry per joint
float64[] mee                 # integral of |P_j| over the cycle, J
float64[] positive_work       # integral of max(P_j, 0), J
float64[] negative_work       # integral of min(P_j, 0), J (<= 0)
float64 mee_total             # sum of mee over joints, J
