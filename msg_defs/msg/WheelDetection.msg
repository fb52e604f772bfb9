# One wheel found by the detector in an image. Box in pixels of the source image.
uint8 WHEEL_UNKNOWN=0
uint8 WHEEL_FRONT=1
uint8 WHEEL_REAR=2

float32 x_min   # px, left edge
float32 y_min   # px, top edge
float32 x_max   # px, right edge
float32 y_max   # px, bottom edge
float32 score   # detector confidence in [0, 1]
uint8 wheel     # WHEEL_* constant
int32 cyclist_index  # wheels of one cyclist share this index within a frame; -1 unknown
