# All tracked cyclists at one image stamp. header.stamp is the image's, header.frame_id base_link.
std_msgs/Header header
CyclistState[] states
