# All wheels found in one image. header is the image's header (stamp and frame_id).
std_msgs/Header header
uint32 image_width   # px, width of the image the boxes refer to
uint32 image_height  # px
WheelDetection[] detections
