# The ellipse fitted to one wheel's tyre outer contour, in image pixels.
float64 center_x    # px
float64 center_y    # px
float64 semi_major  # px, semi_major >= semi_minor
float64 semi_minor  # px
float64 angle       # rad, major axis from image +x toward +y, in [0, pi)
float64 support     # fraction of the perimeter backed by edge pixels with consistent gradient, [0, 1];
                    # 0: no edge backs it, the detection box's inscribed ellipse (an edge-on wheel
                    # the fitter could not fit: trust its position less, its tilt not at all)
float64 residual    # px, RMS distance of the supporting edge pixels to the ellipse (NaN when support is 0)
int32 detection_index  # index into the WheelDetectionArray it was fitted in; -1 full image
uint8 wheel         # WheelDetection WHEEL_* constant copied from the detection
int32 cyclist_index  # the detection's cyclist_index (its group in this frame), -1 unknown
