# Wheel ellipses of one image. header is the image's header.
std_msgs/Header header
WheelEllipse[] ellipses
