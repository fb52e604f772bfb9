# Collision warnings at one image stamp. header.stamp is the image's, header.frame_id base_link.
std_msgs/Header header
uint8 max_level                  # highest level among warnings (LEVEL_NONE when empty)
CollisionWarning[] warnings
