"""The robot's observation frame: the 36 floats its neural_controller writes at each policy
tick (pupper-v3.md section 4.2; neural_controller.hpp kSingleObservationSize), newest frame
first in an H-frame history. Slots, as slices of one frame:"""

FRAME = 36
ANG_VEL = slice(0, 3)  # base angular velocity, body frame (rad/s), from the IMU
GRAVITY = slice(3, 6)  # projected gravity R^T (0, 0, -1), from the IMU orientation
GRAVITY_Z = 5  # kGravityZIndx: -1 in every frame of the initial buffer
COMMAND = slice(6, 9)  # /cmd_vel linear x, linear y, angular z
DESIRED_UP = slice(9, 12)  # /cmd_pose: desired world z in the body frame
JOINT_POS = slice(12, 24)  # joint angles minus default_joint_pos (rad)
LAST_ACTION = slice(24, 36)  # the previous raw network output (tanh, unscaled) x fade-in
MEASURED = slice(0, 24)  # what the controller writes before each inference (the rest: after it)
